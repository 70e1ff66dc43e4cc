"""The thesis's rewards as learning-node reward functions (`train.nodes.rewards`' protocol).

- `FightReward`, `fight_reward`: Table 2 (Experiments 1-3), through the simulator env's own
  weights (`sims.env.FightRewardWeights`), so the node reward and `sims.env.fight_reward` agree.
- `movement_reward`, `targeting_reward`: Table 7 (Experiment 4's *Movement and *Targeting).
- `status_reward`: Table 9 (Appendix A), SUCCESS +100, RUNNING -0.5, FAILURE -10; pair it with
  `train.nodes.rewards.ends_on_success`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from sims.env import FightRewardWeights
from train.nodes.rewards import NodeTrace, Obs, StatusReward
from train.thesis.house_leaves import (
    goal_distance,
    movement_goal,
    placeable_aimed,
    targeting_keeps,
)


@dataclass(frozen=True)
class FightReward(FightRewardWeights):
    """Table 2 as a node reward: `FightRewardWeights.of` the observation after the step (the
    weights are settings: `FightReward(step=0.0, ...)`)."""

    def __call__(self, obs: Obs, next_obs: Obs, node: NodeTrace) -> jax.Array:
        del obs, node
        return self.of(next_obs)


fight_reward = FightReward()
"""Table 2 with the thesis's numbers."""

status_reward = StatusReward(success=100.0, running=-0.5, failure=-10.0)
"""Table 9 with the thesis's numbers."""




def observed_goal(obs: Obs, node: NodeTrace) -> jax.Array:
    """The goal the observation names (`house_leaves.movement_goal`)."""
    del node
    return movement_goal(obs)


@dataclass(frozen=True)
class MovementReward:
    """Table 7, *Movement: `step` per tick plus `distance` x the decrease in distance to the
    goal over the tick. `goal(obs, node)` says where the goal is (by default the observation's:
    `observed_goal`; a tree can read it from the tick's trace instead)."""

    step: float = -0.5
    distance: float = 25.0
    goal: Callable[[Obs, NodeTrace], jax.Array] = observed_goal

    def __call__(self, obs: Obs, next_obs: Obs, node: NodeTrace) -> jax.Array:
        goal = self.goal(obs, node)
        closer = goal_distance(obs, goal) - goal_distance(next_obs, goal)
        return jnp.float32(self.step) + self.distance * closer


@dataclass(frozen=True)
class TargetingReward:
    """Table 7, *Targeting: `step` per tick, `target` when placing would now fill the target
    cell, `strayed` when it leaves its place (`house_leaves.targeting_keeps`: Movement takes
    over). `aim` (0 in Table 7) adds that many per degree the view closes on the face, the
    shaping Table 7 gives Movement's distance."""

    step: float = -0.5
    target: float = 1000.0
    strayed: float = -3000.0
    aim: float = 0.0

    def __call__(self, obs: Obs, next_obs: Obs, node: NodeTrace) -> jax.Array:
        del node
        on = placeable_aimed(next_obs)
        far = ~targeting_keeps(next_obs)
        closer = aim_error(obs) - aim_error(next_obs)
        return (jnp.float32(self.step) + jnp.where(on, self.target, 0.0)
                + jnp.where(far & ~on, self.strayed, 0.0) + self.aim * closer)


def aim_error(obs: Obs) -> jax.Array:
    """Degrees between the view and the face to aim at (|yaw| + |pitch| to its centre)."""
    return jnp.abs(obs["face_yaw"]) + jnp.abs(obs["face_pitch"])


movement_reward = MovementReward()
"""Table 7's *Movement row."""

targeting_reward = TargetingReward()
"""Table 7's *Targeting row."""

shaped_targeting_reward = TargetingReward(aim=5.0)
"""Table 7's *Targeting row plus 5 per degree closed on the face (one 5-degree turn toward it:
25, as one block closer gives Movement); the thesis found Targeting "never able to truly
stabilise" on Table 7's sparse row."""


__all__ = ["FightReward", "MovementReward", "TargetingReward", "aim_error", "fight_reward",
           "movement_reward", "shaped_targeting_reward", "status_reward", "targeting_reward"]

"""Reward functions of learning nodes: `reward(obs, next_obs, node) -> f32`, applied after a tick.

`obs` is the observation dict the tree was ticked on, `next_obs` the one after the simulator
step, and `node` a `NodeTrace`: what that learning node did this tick (for a whole-tree
evaluation, what the root did). All are unbatched; training vmaps them over worlds.

A node may also declare a terminal function of the same arguments (bool): its episode ends,
without bootstrapping, where it is true (Table 9: the episode ends on SUCCESS).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxbt.status import FAILURE, RUNNING, SUCCESS


class NodeTrace(NamedTuple):
    """One node's part of a tick: ticked, the status it returned (INVALID if not ticked), the
    action it chose (0 for a node that is not a learning node) and the whole tree's trace."""

    ticked: jax.Array
    status: jax.Array
    action: jax.Array
    trace: Any


Obs = Mapping[str, jax.Array]
RewardFn = Callable[[Obs, Obs, NodeTrace], jax.Array]
TerminalFn = Callable[[Obs, Obs, NodeTrace], jax.Array]


@dataclass(frozen=True)
class FightReward:
    """Table 2 (Experiment 1): -0.1 per step, +10 x damage dealt, +1000 when the enemy's health
    reaches 0, -10 x damage taken, -1000 when the agent's health reaches 0, all read from the
    observation after the step (`damage_dealt`, `damage_taken`, `enemy_killed`, `agent_died`)."""

    step: float = -0.1
    dealt: float = 10.0
    kill: float = 1000.0
    taken: float = -10.0
    death: float = -1000.0

    def __call__(self, obs: Obs, next_obs: Obs, node: NodeTrace) -> jax.Array:
        del obs, node
        f32 = jnp.float32
        return (
            self.step
            + self.dealt * next_obs["damage_dealt"].astype(f32)
            + self.kill * next_obs["enemy_killed"].astype(f32)
            + self.taken * next_obs["damage_taken"].astype(f32)
            + self.death * next_obs["agent_died"].astype(f32)
        ).astype(f32)


fight_reward = FightReward()
"""Table 2 with the thesis's numbers."""


@dataclass(frozen=True)
class StatusReward:
    """Table 9 (Appendix A): a reward from the status the node returned this tick (for a
    learning control-flow node, its chosen child's): SUCCESS +100, RUNNING -0.5, FAILURE -10.
    Pair it with `ends_on_success` as the node's terminal function."""

    success: float = 100.0
    running: float = -0.5
    failure: float = -10.0

    def __call__(self, obs: Obs, next_obs: Obs, node: NodeTrace) -> jax.Array:
        del obs, next_obs
        s = node.status
        r = jnp.where(s == SUCCESS, self.success,
                      jnp.where(s == RUNNING, self.running,
                                jnp.where(s == FAILURE, self.failure, 0.0)))
        return r.astype(jnp.float32)


status_reward = StatusReward()
"""Table 9 with the thesis's numbers."""


def ends_on_success(obs: Obs, next_obs: Obs, node: NodeTrace) -> jax.Array:
    """Terminal function: the node's episode ends when it returned SUCCESS (Table 9)."""
    del obs, next_obs
    return jnp.asarray(node.status == SUCCESS)


def step_penalty(value: float = -1.0) -> RewardFn:
    """A constant reward per tick (handy for counting ticks or as a baseline)."""

    def reward(obs: Obs, next_obs: Obs, node: NodeTrace) -> jax.Array:
        del obs, next_obs, node
        return jnp.asarray(value, jnp.float32)

    return reward


__all__ = [
    "FightReward", "NodeTrace", "RewardFn", "StatusReward", "TerminalFn", "ends_on_success",
    "fight_reward", "status_reward", "step_penalty",
]

"""The thesis's rewards as learning-node reward functions (`train.nodes.rewards`' protocol).

- `FightReward`, `fight_reward`: Table 2 (Experiments 1-3), through the simulator env's own
  weights (`sims.env.FightRewardWeights`), so the node reward and `sims.env.fight_reward` agree.
- `status_reward`: Table 9 (Appendix A), SUCCESS +100, RUNNING -0.5, FAILURE -10; pair it with
  `train.nodes.rewards.ends_on_success`.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax

from sims.env import FightRewardWeights
from train.nodes.rewards import NodeTrace, Obs, StatusReward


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


__all__ = ["FightReward", "fight_reward", "status_reward"]

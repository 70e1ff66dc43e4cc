"""The one environment contract of train: functional, unbatched, never resetting itself.

`reset(key, params) -> (obs, state)`,
`step(key, state, action, params) -> (obs, state, reward, terminated, truncated, info)`,
`observation_space(params)` and `action_space(params)` (gymnasium spaces; optional where no
learner reads them, as for a tree's worlds, whose observation and action are dicts).
Action masks come from an optional `action_mask(state, params) -> bool[n_logits]` method, or from
`info["action_mask"]` after a step. Wrappers add what an env lacks: batching with auto-reset
(`train.envs.batch.EnvBatch`), pools of fresh worlds (`train.envs.worlds`), episode statistics.
"""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium
import jax


class FunctionalEnv(Protocol):
    """What `train` needs of an environment (gymnax-1.x-like, but without auto-reset)."""

    def reset(self, key: jax.Array, params: Any) -> tuple[Any, Any]: ...

    def step(
        self, key: jax.Array, state: Any, action: jax.Array, params: Any
    ) -> tuple[Any, Any, jax.Array, jax.Array, jax.Array, dict]: ...

    def observation_space(self, params: Any) -> gymnasium.spaces.Space: ...

    def action_space(self, params: Any) -> gymnasium.spaces.Space: ...


__all__ = ["FunctionalEnv"]

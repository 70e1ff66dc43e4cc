"""The learner interface DQN and PPO share, used by flat-env training and by learning nodes.

A learner is built from its config for one action space and observation size
(`config.learner(spec, obs_size)`) and offers:

- `init(key, params=None) -> LearnerState`: network (or the given parameters), optimiser, buffer;
- `act_params(net, explore, temperature=None)` and `act(params, obs, mask, key) -> (action,
  extras)`: the policy, for any leading batch shape; `explore` is DQN's epsilon or, for PPO, 1
  (sample) / 0 (argmax); `extras` is what `update` needs back (PPO's log-probs and values);
- `explore(state, env_steps)` (the behaviour setting now) and `final_explore()` (when acting as
  trained, e.g. in evaluation);
- `update(state, batch, key, env_steps_before, env_steps) -> (state, metrics)`: learn from one
  time-major (T, N) chunk of transitions.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax
from flax import struct

from train.core import ActionSpec, Transition


@struct.dataclass
class LearnerState:
    """A learner's state; fields an algorithm does not use are None (PPO: no target or buffer;
    a frozen node: only params). Counters are int32 scalars."""

    params: Any
    target_params: Any
    opt_state: Any
    buffer: Any
    seen: jax.Array  # transitions learnt from so far
    grad_steps: jax.Array


@struct.dataclass
class Batch:
    """One rollout chunk for a learner, time-major (T, N).

    `valid` (bool (T, N)) marks the steps that are the learner's (a learning node's ticks);
    None means every step is, and that next_obs[t] is obs[t + 1] unless step t ended an episode
    (a flat environment's rollout), which PPO uses to skip critic passes.
    """

    transition: Transition
    extras: Any
    valid: jax.Array | None = None


class Learner(Protocol):
    """What `train.algos.trainer.make_train` and `train.nodes` need of an algorithm."""

    name: str
    config: Any
    spec: ActionSpec
    obs_size: int
    network: Any

    def init(self, key: jax.Array, params: Any = None) -> LearnerState: ...

    def act_params(self, net: Any, explore: Any = 0.0, temperature: Any = None
                   ) -> dict[str, Any]: ...

    def act(self, params: dict[str, Any], obs: jax.Array, mask: jax.Array | None,
            key: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]: ...

    def explore(self, state: LearnerState, env_steps: jax.Array) -> jax.Array: ...

    def final_explore(self) -> float: ...

    def update(self, state: LearnerState, batch: Batch, key: jax.Array,
               env_steps_before: jax.Array, env_steps: jax.Array
               ) -> tuple[LearnerState, dict[str, jax.Array]]: ...


def check_config(config: Any, positive: tuple[str, ...], per_update: str) -> None:
    """Checks DQN and PPO configs share: fields that must be >= 1, a schedule of whole update
    chunks (`per_update` names the env steps one update takes), and positive layer widths."""
    cls = type(config).__name__
    for name in positive:
        if getattr(config, name) < 1:
            raise ValueError(f"{cls}.{name} must be >= 1, got {getattr(config, name)}")
    if config.num_updates % config.updates_per_call:
        raise ValueError(
            f"{cls}.updates_per_call={config.updates_per_call} must divide num_updates="
            f"{config.num_updates} (total_timesteps // ({per_update}))"
        )
    if not config.widths or any(w < 1 for w in config.widths):
        raise ValueError(f"{cls}.widths must be positive ints, got {config.widths}")


__all__ = ["Batch", "Learner", "LearnerState", "check_config"]

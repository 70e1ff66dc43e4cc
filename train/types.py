"""Plain data shared by the trainers: transitions, trainer state and the Trainer handle."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
from flax import struct

PyTree = Any


@struct.dataclass
class Transition:
    """One environment step of a batch of worlds, as the learners see it.

    `next_obs` is the observation the action led to, before any auto-reset (the final observation
    when the episode ended), so truncated episodes can be bootstrapped from it.
    """

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    next_obs: jax.Array
    mask: jax.Array  # bool (..., n_logits): actions allowed at `obs`
    next_mask: jax.Array  # bool (..., n_logits): actions allowed at `next_obs`


@struct.dataclass
class EnvBatchState:
    """A vmapped batch of environments plus the running statistics of their current episodes."""

    env_state: PyTree
    obs: jax.Array
    mask: jax.Array
    episode_return: jax.Array  # f32 (n_envs,) return so far of each running episode
    episode_length: jax.Array  # i32 (n_envs,)


@struct.dataclass
class TrainerState:
    """Everything a run needs to continue exactly: checkpoint this and resume from it.

    `target_params` and `buffer` are None for PPO. Counters are int32 scalars.
    """

    params: PyTree
    target_params: PyTree
    opt_state: PyTree
    buffer: PyTree
    env: EnvBatchState
    key: jax.Array
    update_step: jax.Array  # updates done so far (one per rollout for PPO, per train_freq for DQN)
    env_steps: jax.Array  # environment transitions collected, summed over the env batch
    grad_steps: jax.Array  # optimiser steps taken


@dataclass(frozen=True)
class Trainer:
    """The pure functions of one configured run (all jittable; close over config and env).

    - `init(key) -> TrainerState`
    - `update(state) -> (state, metrics)`: `config.updates_per_call` updates as one `lax.scan`;
      every metric has a leading axis of that length.
    - `train(key) -> (state, metrics)`: the whole run; metrics have a leading axis `num_updates`.
    - `act(params, obs, key, greedy=True, mask=None) -> action` for any leading batch shape.
    - `evaluate(params, key, n_episodes) -> returns` (f32 (n_episodes,)), greedy.
    """

    config: Any
    env: Any
    env_params: Any
    init: Callable[[jax.Array], TrainerState]
    update: Callable[[TrainerState], tuple[TrainerState, dict]]
    train: Callable[[jax.Array], tuple[TrainerState, dict]]
    act: Callable[..., jax.Array]
    evaluate: Callable[[PyTree, jax.Array, int], jax.Array]
    num_updates: int
    network: Any = None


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

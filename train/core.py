"""Plain data every layer of train shares: a transition and the shape of a discrete action space."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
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
    # f32 (...): the bootstrap's discount where a transition spans several ticks (an option:
    # gamma^k); None: one step, the learner's gamma
    discount: jax.Array | None = None


@dataclass(frozen=True)
class ActionSpec:
    """Shape of a discrete action space: `nvec[i]` choices for sub-action i.

    A Discrete space has one sub-action and its actions are scalars; a MultiDiscrete space's
    actions have shape (len(nvec),). Logits and masks are flat: (sum(nvec),).
    """

    nvec: tuple[int, ...]
    scalar: bool

    @property
    def n_logits(self) -> int:
        return int(sum(self.nvec))

    @classmethod
    def from_space(cls, space: gymnasium.spaces.Space) -> ActionSpec:
        if isinstance(space, gymnasium.spaces.Discrete):
            if int(space.start) != 0:
                raise ValueError(f"action_space: Discrete start must be 0, got {space.start}")
            return cls(nvec=(int(space.n),), scalar=True)
        if isinstance(space, gymnasium.spaces.MultiDiscrete):
            nvec = np.asarray(space.nvec)
            if nvec.ndim != 1:
                raise ValueError(f"action_space: MultiDiscrete nvec must be 1-D, got {nvec.shape}")
            return cls(nvec=tuple(int(n) for n in nvec), scalar=False)
        raise TypeError(
            "action_space: expected gymnasium Discrete or MultiDiscrete, "
            f"got {type(space).__name__}"
        )

    def example_action(self) -> jax.Array:
        """A zero action of this space (a scalar, or one entry per sub-action)."""
        return (jnp.zeros((), jnp.int32) if self.scalar
                else jnp.zeros((len(self.nvec),), jnp.int32))


def obs_size(space: gymnasium.spaces.Space) -> int:
    """Flat size of a Box observation space (the learners read flat float vectors)."""
    if not isinstance(space, gymnasium.spaces.Box):
        raise TypeError(f"observation_space: expected gymnasium Box, got {type(space).__name__}")
    return int(np.prod(space.shape))


def example_transition(obs_dim: int, spec: ActionSpec, discounted: bool = False) -> Transition:
    """Zeros shaped like one unbatched transition (what a replay buffer is allocated from);
    `discounted` transitions carry their own discount (options spanning several ticks)."""
    obs = jnp.zeros((obs_dim,), jnp.float32)
    mask = jnp.ones((spec.n_logits,), bool)
    flag = jnp.zeros((), bool)
    discount = jnp.ones((), jnp.float32) if discounted else None
    return Transition(obs, spec.example_action(), jnp.zeros((), jnp.float32), flag, flag, obs,
                      mask, mask, discount)


__all__ = ["ActionSpec", "PyTree", "Transition", "example_transition", "obs_size"]

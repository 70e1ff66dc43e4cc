"""Mob-rotation worlds with a chosen mix of enemy types, and the evaluation reset that plays each
type equally often.

The thesis rotated the enemy once per mission, so each type got the same number of missions,
and the creeper, whose missions are ~10x shorter, got ~10x less experience. `TypedWorlds` draws
each new mission's enemy type from `type_weights` instead; `inverse_length_weights` gives the
mix in which every type gets the same expected number of ticks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from sims.pool import fresh_keys, replace_finished
from train.envs.worlds import SimWorlds


def inverse_length_weights(mean_lengths: Sequence[float]) -> tuple[float, ...]:
    """Type probabilities proportional to 1 / mean mission length (equal expected ticks)."""
    lengths = np.asarray(mean_lengths, np.float64)
    if lengths.ndim != 1 or not np.all(lengths > 0):
        raise ValueError(f"mean mission lengths must be positive, got {mean_lengths!r}")
    w = 1.0 / lengths
    return tuple(float(x) for x in w / w.sum())


@dataclass(frozen=True, eq=False)
class TypedWorlds(SimWorlds):
    """A `mob_rotation`-like scenario in which each mission's enemy type is drawn from
    `type_weights` (one per type, summing to 1; () for uniform), at reset and at every
    mission's end."""

    type_weights: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        n = int(self.static.n_mob_types)
        w = tuple(float(x) for x in self.type_weights) or tuple([1.0 / n] * n)
        if len(w) != n or min(w) < 0 or abs(sum(w) - 1.0) > 1e-6:
            raise ValueError(f"TypedWorlds.type_weights must be {n} non-negative numbers "
                             f"summing to 1, got {self.type_weights!r}")
        object.__setattr__(self, "type_weights", w)

    def _draw(self, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
        logits = jnp.log(jnp.asarray(self.type_weights, jnp.float32))
        return jax.random.categorical(key, logits, shape=shape).astype(jnp.int32)

    def reset(self, key: jax.Array, params=None):
        import sims

        params = self.params if params is None else params
        k_type, k_world = jax.random.split(key)
        world = sims.reset(k_world, params, self.static, self._draw(k_type, ()))
        return self.observation(world, params), world

    def reset_done(self, key, pool, obs, state, done):
        """Replace each finished world by a pool world of a freshly drawn type (pool world i has
        type i mod n_types), with a fresh key (`sims.pool.fresh_keys`)."""
        n_types = int(self.static.n_mob_types)
        size = pool.state.mission.shape[0]
        k_type, k_pick, k_world = jax.random.split(key, 3)
        kind = self._draw(k_type, done.shape)
        groups = max(size // n_types, 1)
        pick = jnp.minimum(jax.random.randint(k_pick, done.shape, 0, groups) * n_types + kind,
                           size - 1)
        obs, state = replace_finished(done, pick, (pool.obs, pool.state), (obs, state))
        return obs, fresh_keys(k_world, done, state)


def rotation_reset(worlds: SimWorlds):
    """An evaluation `reset(key, n)` whose mission i fights enemy type i mod n_types."""
    import sims

    n_types = int(worlds.static.n_mob_types)

    def reset(key: jax.Array, n: int):
        def one(k: jax.Array, i: jax.Array):
            world = sims.reset(k, worlds.params, worlds.static, i % n_types)
            return worlds.observation(world, worlds.params), world

        return jax.vmap(one)(jax.random.split(key, n), jnp.arange(n, dtype=jnp.int32))

    return reset


def rotation_types(n: int, n_types: int) -> np.ndarray:
    """The enemy type of each mission of `rotation_reset`."""
    return np.arange(n) % n_types


__all__ = ["TypedWorlds", "inverse_length_weights", "rotation_reset", "rotation_types"]

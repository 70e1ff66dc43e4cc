"""Cheap batched auto-reset: finished worlds are replaced by worlds from a pool generated ahead,
so no world is generated inside the step loop."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sims.scenarios import reset
from sims.state import Params, StaticParams, World


def make_pool(
    key: jax.Array, params: Params, static: StaticParams, size: int, chunk: int = 64
) -> World:
    """`size` worlds (batched pytree) generated with `lax.map` in chunks of `chunk` (vmapped world
    generation slows sharply with batch size on XLA:CPU). Pool world i has mission number i, so a
    mob-rotation pool cycles through the enemy types."""
    if size < 1:
        raise ValueError(f"pool size must be >= 1, got {size}")
    keys = jax.random.split(key, size)
    missions = jnp.arange(size, dtype=jnp.int32)
    return jax.lax.map(
        lambda km: reset(km[0], params, static, km[1]),
        (keys, missions),
        batch_size=min(chunk, size),
    )


def reset_done(worlds: World, pool: World, key: jax.Array, n_mob_types: int = 1) -> World:
    """Replace each world whose mission is over by a pool world (picked at random, keeping the
    mob rotation: the new world's enemy type is the next one after the finished world's); the
    mission counter carries on. Only a gather and a select over the tree."""
    finished = worlds.mission_over
    batch = finished.shape[0]
    size = pool.mission.shape[0]
    groups = max(size // n_mob_types, 1)
    next_mission = worlds.mission + 1
    pick = jax.random.randint(key, (batch,), 0, groups) * n_mob_types + next_mission % n_mob_types
    pick = jnp.minimum(pick, size - 1)
    fresh = jax.tree.map(lambda p: p[pick], pool)
    fresh = fresh.replace(mission=next_mission)

    def choose(new, old):
        mask = finished.reshape((batch,) + (1,) * (old.ndim - 1))
        return jnp.where(mask, new, old)

    return jax.tree.map(choose, fresh, worlds)

"""Cheap batched auto-reset: finished worlds are replaced by worlds from a pool generated ahead,
so no world is generated inside the step loop."""

from __future__ import annotations

from typing import Any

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


def select_worlds(pred: jax.Array, on_true: Any, on_false: Any) -> Any:
    """Per-world `where` over batched pytrees (`pred` of shape (n,))."""

    def pick(a: jax.Array, b: jax.Array) -> jax.Array:
        return jnp.where(pred.reshape(pred.shape + (1,) * (a.ndim - pred.ndim)), a, b)

    return jax.tree.map(pick, on_true, on_false)


def sparse_reset_limit(batch: int) -> int:
    """How many finished worlds a tick replaces by scattering (`replace_finished`): 1/16 of the
    batch, at least 8; more in one tick fall back to the dense select."""
    return min(batch, max(8, batch // 16))


def replace_finished(done: jax.Array, pick: jax.Array, pool: Any, current: Any) -> Any:
    """`current` (any batched pytree) with each finished world `i` (`done[i]`) replaced by
    `pool[pick[i]]`.

    Few worlds finish in a tick, so the usual path scatters just those (up to
    `sparse_reset_limit`) into `current` in place; a gather and select over the whole batch
    (whole voxel grids) cost ~9 ms a tick at 4096 worlds. More finished worlds than the limit
    take that dense path. Both paths give the same result."""
    batch = done.shape[0]
    limit = sparse_reset_limit(batch)

    def sparse(cur: Any) -> Any:
        rows = jnp.nonzero(done, size=limit, fill_value=batch)[0]  # `batch`: no world, dropped
        src = pick[jnp.minimum(rows, batch - 1)]
        return jax.tree.map(lambda c, p: c.at[rows].set(p[src], mode="drop"), cur, pool)

    def dense(cur: Any) -> Any:
        return select_worlds(done, jax.tree.map(lambda p: p[pick], pool), cur)

    return jax.lax.cond(done.sum() <= limit, sparse, dense, current)


def fresh_keys(key: jax.Array, done: jax.Array, worlds: Any) -> Any:
    """`worlds` (batched, with a `key` field) with each finished world (`done`) given a key of
    its own from `key`. A pool world carries the key it was generated with, and its per-tick
    noise is drawn from that key, so without this every mission started from pool world i
    would replay the same mob and arrow noise."""
    new = jax.random.split(key, done.shape[0])
    return worlds.replace(key=jax.lax.select(done, new, worlds.key))


def rotation_pick(key: jax.Array, mission: jax.Array, size: int, n_mob_types: int = 1
                  ) -> jax.Array:
    """For each world (its `mission` number), a random pool index whose enemy type is the next
    in rotation (pool world i has type i mod `n_mob_types`)."""
    groups = max(size // n_mob_types, 1)
    pick = jax.random.randint(key, mission.shape, 0, groups) * n_mob_types
    return jnp.minimum(pick + (mission + 1) % n_mob_types, size - 1)


def reset_done(worlds: World, pool: World, key: jax.Array, n_mob_types: int = 1) -> World:
    """Replace each world whose mission is over by a pool world (picked at random, keeping the
    mob rotation: the new world's enemy type is the next one after the finished world's); the
    mission counter carries on, and each new world gets a fresh key (`fresh_keys`). Only the
    finished worlds are written (`replace_finished`)."""
    finished = worlds.mission_over
    k_pick, k_world = jax.random.split(key)
    pick = rotation_pick(k_pick, worlds.mission, pool.mission.shape[0], n_mob_types)
    new = fresh_keys(k_world, finished, replace_finished(finished, pick, pool, worlds))
    return new.replace(mission=jnp.where(finished, worlds.mission + 1, worlds.mission))

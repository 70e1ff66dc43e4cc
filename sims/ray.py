"""The eye ray: a fixed-length DDA voxel traversal (Amanatides & Woo) plus ray/box tests."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from sims import constants as const
from sims.grid import block_at, flat_index, in_bounds

_BIG = 1e9


@struct.dataclass
class RayHit:
    """The first non-air block a ray enters within `max_distance`."""

    hit: jax.Array  # bool ()
    cell: jax.Array  # i32 (3,)
    face: jax.Array  # i32 () 1..6 (constants.FACE_NORMALS), 0 none
    block: jax.Array  # i32 ()
    distance: jax.Array  # f32 () inf when none
    covered: jax.Array  # f32 () distance up to which every cell was examined


def cast(
    grid: jax.Array, origin: jax.Array, direction: jax.Array, max_distance: jax.Array, steps: int
) -> RayHit:
    """Walk `steps` cell boundaries from `origin` along unit `direction`; report the first non-air
    block entered at distance <= max_distance. The origin's own cell is not tested."""
    cell = jnp.floor(origin).astype(jnp.int32)
    step = jnp.where(direction >= 0, 1, -1).astype(jnp.int32)
    tiny = jnp.abs(direction) < 1e-9
    inv = 1.0 / jnp.where(tiny, 1.0, jnp.abs(direction))
    t_delta = jnp.where(tiny, _BIG, inv)
    next_edge = jnp.where(step > 0, cell + 1.0, cell.astype(jnp.float32))
    t_max = jnp.where(tiny, _BIG, jnp.abs(next_edge - origin) * inv)

    hit = jnp.asarray(False)
    hit_cell = cell
    hit_face = jnp.asarray(0, jnp.int32)
    hit_block = jnp.asarray(0, jnp.int32)
    hit_t = jnp.asarray(jnp.inf, jnp.float32)
    t = jnp.asarray(0.0, jnp.float32)
    axes = jnp.arange(3)
    for _ in range(steps):
        axis = jnp.argmin(t_max)
        onehot = axes == axis
        t = jnp.min(t_max)
        cell = cell + jnp.where(onehot, step, 0)
        t_max = t_max + jnp.where(onehot, t_delta, 0.0)
        block = block_at(grid, cell)
        new = (~hit) & (block != const.Block.AIR) & (t <= max_distance)
        face = 1 + 2 * axis + (step[axis] < 0)
        hit_cell = jnp.where(new, cell, hit_cell)
        hit_face = jnp.where(new, face, hit_face)
        hit_block = jnp.where(new, block, hit_block)
        hit_t = jnp.where(new, t, hit_t)
        hit = hit | new
    covered = jnp.minimum(jnp.min(t_max), _BIG)
    return RayHit(
        hit=hit,
        cell=hit_cell,
        face=hit_face.astype(jnp.int32),
        block=hit_block,
        distance=hit_t,
        covered=jnp.where(hit, hit_t, covered),
    )


def ray_box(origin: jax.Array, direction: jax.Array, lo: jax.Array, hi: jax.Array) -> jax.Array:
    """Distance along the ray to the box [lo, hi] (slab test); inf when missed or behind."""
    tiny = jnp.abs(direction) < 1e-9
    inv = 1.0 / jnp.where(tiny, 1.0, direction)
    t1 = (lo - origin) * inv
    t2 = (hi - origin) * inv
    inside = (origin >= lo) & (origin <= hi)
    t_near = jnp.where(tiny, jnp.where(inside, -_BIG, _BIG), jnp.minimum(t1, t2))
    t_far = jnp.where(tiny, jnp.where(inside, _BIG, -_BIG), jnp.maximum(t1, t2))
    enter, leave = jnp.max(t_near), jnp.min(t_far)
    ok = (enter <= leave) & (leave >= 0)
    return jnp.where(ok, jnp.maximum(enter, 0.0), jnp.inf)


def segment_box(start: jax.Array, delta: jax.Array, lo: jax.Array, hi: jax.Array) -> jax.Array:
    """Fraction in [0, 1] of segment start -> start + delta where it enters the box; inf if not."""
    length = jnp.linalg.norm(delta)
    t = ray_box(start, delta / jnp.maximum(length, 1e-9), lo, hi)
    return jnp.where(t <= length, t / jnp.maximum(length, 1e-9), jnp.inf)


def flat_cell(grid: jax.Array, hit: RayHit) -> jax.Array:
    """Flat index of the hit cell, -1 when nothing was hit or it lies outside the grid."""
    ok = hit.hit & in_bounds(grid, hit.cell)
    return jnp.where(ok, flat_index(grid, hit.cell), -1)

"""The eye ray: a fixed-length DDA voxel traversal (Amanatides & Woo) plus ray/box tests."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from sims import constants as const
from sims.grid import flat_index, in_bounds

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
    block entered at distance <= max_distance. The origin's own cell is not tested.

    A `fori_loop`: unrolled, XLA:CPU duplicates the chained gathers across fusions.
    """
    X, Y, Z = grid.shape
    flat = grid.reshape(-1)
    strides = (Y * Z, Z, 1)
    cell = [jnp.floor(origin[a]).astype(jnp.int32) for a in range(3)]
    sign = [jnp.where(direction[a] >= 0, 1, -1).astype(jnp.int32) for a in range(3)]
    t_max, t_delta = [], []
    for a in range(3):
        tiny = jnp.abs(direction[a]) < 1e-9
        inv = 1.0 / jnp.where(tiny, 1.0, jnp.abs(direction[a]))
        edge = jnp.where(sign[a] > 0, cell[a] + 1.0, cell[a].astype(jnp.float32))
        t_delta.append(jnp.where(tiny, _BIG, inv))
        t_max.append(jnp.where(tiny, _BIG, jnp.abs(edge - origin[a]) * inv))

    sign = jnp.stack(sign)
    t_delta = jnp.stack(t_delta)
    limits = jnp.asarray([X, Y, Z], jnp.int32)
    stride = jnp.asarray(strides, jnp.int32)

    def body(_, carry):
        cell, t_max, hit, hit_cell, hit_face, hit_block, hit_t = carry
        take_x = (t_max[0] <= t_max[1]) & (t_max[0] <= t_max[2])
        take_y = ~take_x & (t_max[1] <= t_max[2])
        takes = jnp.stack([take_x, take_y, ~take_x & ~take_y])
        t = jnp.min(t_max)
        cell = cell + jnp.where(takes, sign, 0)
        t_max = t_max + jnp.where(takes, t_delta, 0.0)
        inside = jnp.all((cell >= 0) & (cell < limits))
        value = flat[jnp.sum(jnp.clip(cell, 0, limits - 1) * stride)].astype(jnp.int32)
        block = jnp.where(inside, value, jnp.where(cell[1] >= Y, 0, const.Block.WALL))
        new = (~hit) & (block != const.Block.AIR) & (t <= max_distance)
        face = jnp.where(take_x, 1, jnp.where(take_y, 3, 5)) + jnp.any(takes & (sign < 0))
        return (
            cell,
            t_max,
            hit | new,
            jnp.where(new, cell, hit_cell),
            jnp.where(new, face, hit_face),
            jnp.where(new, block, hit_block),
            jnp.where(new, t, hit_t),
        )

    init = (
        jnp.stack(cell),
        jnp.stack(t_max),
        jnp.asarray(False),
        jnp.stack(cell),
        jnp.asarray(0, jnp.int32),
        jnp.asarray(0, jnp.int32),
        jnp.asarray(jnp.inf, jnp.float32),
    )
    _, t_max, hit, hit_cell, hit_face, hit_block, hit_t = jax.lax.fori_loop(0, steps, body, init)
    covered = jnp.min(t_max)
    return RayHit(
        hit=hit,
        cell=hit_cell,
        face=hit_face.astype(jnp.int32),
        block=hit_block,
        distance=hit_t,
        covered=jnp.where(hit, hit_t, jnp.minimum(covered, _BIG)),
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

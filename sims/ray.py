"""The eye ray: a fixed-length DDA voxel traversal (Amanatides & Woo) plus ray/box tests."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from sims import constants as const
from sims.fusion import fence
from sims.physics import length

_BIG = 1e9


@struct.dataclass
class RayHit:
    """The first non-air block a ray enters within `max_distance`."""

    hit: jax.Array  # bool ()
    cell: jax.Array  # i32 (3,)
    index: jax.Array  # i32 () the hit cell's flat index, -1 when none or outside the grid
    face: jax.Array  # i32 () 1..6 (constants.FACE_NORMALS), 0 none
    block: jax.Array  # i32 ()
    distance: jax.Array  # f32 () inf when none
    covered: jax.Array  # f32 () distance up to which every cell was examined


def cast(
    grid: jax.Array, origin: jax.Array, direction: jax.Array, max_distance: jax.Array, steps: int
) -> RayHit:
    """Walk `steps` cell boundaries from `origin` along unit `direction`; report the first non-air
    block entered at distance <= max_distance. The origin's own cell is not tested.

    The cells a ray crosses do not depend on the blocks, so a `scan` walks them (arithmetic
    only) and one gather reads all `steps` cells: under `vmap` on XLA:CPU a gather costs about
    as much as fifty elementwise ops, and unrolling the walk doubles the step's compile time.
    The walk emits only a cell code (flat index, or where it left the grid) and the crossing's
    distance and axis; the hit cell and face follow from the axes crossed up to the hit.
    """
    X, Y, Z = grid.shape
    cell = jnp.floor(origin).astype(jnp.int32)
    sign = jnp.where(direction >= 0, 1, -1).astype(jnp.int32)
    tiny = jnp.abs(direction) < 1e-9
    inv = 1.0 / jnp.where(tiny, 1.0, jnp.abs(direction))
    edge = jnp.where(sign > 0, cell + 1.0, cell.astype(jnp.float32))
    t_delta = jnp.where(tiny, _BIG, inv)
    t_max = jnp.where(tiny, _BIG, jnp.abs(edge - origin) * inv)

    def walk(carry, _):
        cell, t_max = carry  # per-axis scalars: (3,)-vector ops do not vectorize under vmap
        take_x = (t_max[0] <= t_max[1]) & (t_max[0] <= t_max[2])
        take_y = ~take_x & (t_max[1] <= t_max[2])
        takes = (take_x, take_y, ~take_x & ~take_y)
        t = jnp.minimum(jnp.minimum(t_max[0], t_max[1]), t_max[2])
        cell = tuple(jnp.where(takes[a], cell[a] + sign[a], cell[a]) for a in range(3))
        t_max = tuple(jnp.where(takes[a], t_max[a] + t_delta[a], t_max[a]) for a in range(3))
        axis = jnp.where(take_x, 0, jnp.where(take_y, 1, 2))
        inside = (
            (cell[0] >= 0) & (cell[0] < X) & (cell[1] >= 0) & (cell[1] < Y)
            & (cell[2] >= 0) & (cell[2] < Z)
        )
        code = jnp.where(  # flat index; -1 above the grid (air), -2 beside or below it (wall)
            inside, (cell[0] * Y + cell[1]) * Z + cell[2], jnp.where(cell[1] >= Y, -1, -2)
        )
        return (cell, t_max), (code, t, axis)

    carry = (tuple(cell[a] for a in range(3)), tuple(t_max[a] for a in range(3)))
    (_, t_max), (codes, ts, axes) = jax.lax.scan(walk, carry, None, length=steps)
    values = fence(grid.reshape(-1)[fence(jnp.maximum(codes, 0))].astype(jnp.int32))
    outside = jnp.where(codes == -1, const.Block.AIR, const.Block.WALL)
    blocks = jnp.where(codes >= 0, values, outside)
    candidate = (blocks != const.Block.AIR) & (ts <= max_distance)
    hit = jnp.any(candidate)
    first = jnp.argmax(candidate)
    walked = jnp.arange(steps) <= first
    moves = jnp.stack([jnp.sum((axes == a) & walked) for a in range(3)])
    axis = axes[first]
    face = 1 + 2 * axis + (sign[axis] < 0).astype(jnp.int32)  # constants.FACE_NORMALS order
    covered = jnp.minimum(jnp.minimum(t_max[0], t_max[1]), t_max[2])
    hit_t = jnp.where(hit, ts[first], jnp.inf)
    return RayHit(
        hit=hit,
        cell=jnp.where(hit, cell + sign * moves, cell),
        index=jnp.where(hit & (codes[first] >= 0), codes[first], -1),
        face=jnp.where(hit, face, 0).astype(jnp.int32),
        block=jnp.where(hit, blocks[first], 0).astype(jnp.int32),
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
    span = length(delta)
    t = ray_box(start, delta / jnp.maximum(span, 1e-9), lo, hi)
    return jnp.where(t <= span, t / jnp.maximum(span, 1e-9), jnp.inf)

"""Reading and writing the voxel grid by integer cell (gathers, never whole-grid ops)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sims import constants as const
from sims.fusion import fence


def flat_index(grid: jax.Array, cell: jax.Array) -> jax.Array:
    """Flat index of integer cells (..., 3) in a (X, Y, Z) grid (no bounds check)."""
    _, Y, Z = grid.shape
    return (cell[..., 0] * Y + cell[..., 1]) * Z + cell[..., 2]


def unflat_index(grid: jax.Array, index: jax.Array) -> jax.Array:
    """Integer cell (..., 3) of a flat index."""
    _, Y, Z = grid.shape
    return jnp.stack([index // (Y * Z), (index // Z) % Y, index % Z], axis=-1)


def in_bounds(grid: jax.Array, cell: jax.Array) -> jax.Array:
    """Whether integer cells (..., 3) lie inside the grid."""
    shape = jnp.asarray(grid.shape, jnp.int32)
    return jnp.all((cell >= 0) & (cell < shape), axis=-1)


def block_at(grid: jax.Array, cell: jax.Array) -> jax.Array:
    """Block ids (int32) at integer cells (..., 3): outside the sides and below the floor is WALL,
    above the top reads AIR, so nothing leaves the world and the sky is open."""
    X, Y, Z = grid.shape
    x, y, z = cell[..., 0], cell[..., 1], cell[..., 2]
    inside = (x >= 0) & (x < X) & (y >= 0) & (y < Y) & (z >= 0) & (z < Z)
    flat = grid.reshape(-1)
    idx = (jnp.clip(x, 0, X - 1) * Y + jnp.clip(y, 0, Y - 1)) * Z + jnp.clip(z, 0, Z - 1)
    value = fence(flat[fence(idx)].astype(jnp.int32))
    outside = jnp.where(y >= Y, const.Block.AIR, const.Block.WALL)
    return jnp.where(inside, value, outside)


def is_solid(block: jax.Array) -> jax.Array:
    """Whether block ids collide (`constants.SOLID`: all but air and the passable door), as two
    compares: under vmap a table lookup is a gather and costs far more."""
    return (block != const.Block.AIR) & (block != const.Block.DOOR)


def solid_at(grid: jax.Array, cell: jax.Array) -> jax.Array:
    """Whether the blocks at integer cells (..., 3) are solid (collide)."""
    return is_solid(block_at(grid, cell))


def cell_of(point: jax.Array) -> jax.Array:
    """Integer cell containing a point (..., 3)."""
    return jnp.floor(point).astype(jnp.int32)


def write_cell(grid: jax.Array, index: jax.Array, value: jax.Array, do: jax.Array) -> jax.Array:
    """The grid with one flat cell set to `value` where `do` (one scatter; skipped cells drop)."""
    target = jnp.where(do, index, grid.size)
    return (
        grid.reshape(-1).at[target].set(value.astype(grid.dtype), mode="drop").reshape(grid.shape)
    )


def column_dtype(height: int) -> jnp.dtype:
    """The smallest unsigned dtype with a bit per cell of a column `height` cells tall."""
    if height > 32:
        raise ValueError(f"grid height {height} exceeds 32 cells (one uint32 bit per cell)")
    return jnp.dtype(jnp.uint8 if height <= 8 else jnp.uint16 if height <= 16 else jnp.uint32)


def solid_columns(grid: jax.Array) -> jax.Array:
    """(X, Z) bit masks over y of the solid cells of each column (bit y set: grid[x, y, z] is
    solid). A whole-grid pass: for building worlds; `step` keeps the masks in step with the grid
    through `write_block`."""
    Y = grid.shape[1]
    dtype = column_dtype(Y)
    solid = is_solid(grid)
    bits = jnp.left_shift(jnp.uint32(1), jnp.arange(Y, dtype=jnp.uint32))
    masks = jnp.sum(jnp.where(solid, bits[None, :, None], jnp.uint32(0)), axis=1, dtype=jnp.uint32)
    return masks.astype(dtype)


def solid_in_columns(columns: jax.Array, height: int, x, y, z) -> jax.Array:
    """`solid_at` of integer cells (one array per axis) read from the column masks: a gather
    from the (X, Z) masks (the whole batch's masks stay in cache, unlike its grids)."""
    X, Z = columns.shape
    inside = (x >= 0) & (x < X) & (z >= 0) & (z < Z)
    col = columns.reshape(-1)[fence(jnp.clip(x, 0, X - 1) * Z + jnp.clip(z, 0, Z - 1))]
    bit = (fence(col.astype(jnp.uint32)) >> jnp.clip(y, 0, 31).astype(jnp.uint32)) & jnp.uint32(1)
    return (y < height) & (~inside | (y < 0) | (bit == 1))  # above the top: air, as block_at


def write_block(
    grid: jax.Array,
    columns: jax.Array,
    index: jax.Array,
    value: jax.Array,
    do: jax.Array,
    also: tuple[jax.Array, jax.Array, jax.Array] | None = None,
) -> tuple[jax.Array, jax.Array]:
    """`write_cell` that also updates the cell's bit in the column masks (`solid_columns`).
    `also` = (index, value, do) writes a second cell in the same scatter (under vmap one scatter
    costs far less than two); it must be passable before and after (its bit is left as it is):
    a door's other half."""
    _, Y, Z = grid.shape
    x, y, z = index // (Y * Z), (index // Z) % Y, index % Z
    col = x * Z + z
    flat = columns.reshape(-1)
    bit = jnp.left_shift(jnp.uint32(1), jnp.clip(y, 0, Y - 1).astype(jnp.uint32))
    old = flat[jnp.clip(col, 0, flat.shape[0] - 1)].astype(jnp.uint32)
    solid = is_solid(value)
    new = jnp.where(solid, old | bit, old & ~bit).astype(columns.dtype)
    target = jnp.where(do, col, flat.shape[0])
    columns = flat.at[target].set(new, mode="drop").reshape(columns.shape)
    if also is not None:
        index = jnp.stack([index, also[0]])
        value = jnp.stack([value.astype(jnp.int32), also[1].astype(jnp.int32)])
        do = jnp.stack([do, also[2]])
    return write_cell(grid, index, value, do), columns

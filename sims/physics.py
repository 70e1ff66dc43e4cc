"""Box motion against solid blocks: axis-separated sweeps that read only the cells at the box's
leading face, so a body never enters a solid block (moves per tick stay below one block)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sims import constants as const
from sims.grid import solid_at

_EPS = 1e-4  # cells a box edge merely touches are not overlapped
_GAP = 1e-3  # a blocked box stops this far short of the block face


def _span(lo: jax.Array, hi: jax.Array, n: int) -> tuple[jax.Array, jax.Array]:
    """The first `n` cells from floor(lo), and which of them the interval [lo, hi] overlaps."""
    first = jnp.floor(lo + _EPS).astype(jnp.int32)
    last = jnp.floor(hi - _EPS).astype(jnp.int32)
    cells = first + jnp.arange(n, dtype=jnp.int32)
    return cells, cells <= last


def _sweep_axis(grid, pos, delta, axis, half_width, height):
    """Move `pos` by `delta` along one axis, stopping at the first solid block: (pos, hit)."""
    lo = pos - jnp.asarray([half_width, 0.0, half_width])
    hi = pos + jnp.asarray([half_width, height, half_width])
    new = pos[axis] + delta
    moving_up = delta > 0
    if axis == 1:
        lead = jnp.where(moving_up, jnp.ceil(new + height) - 1, jnp.floor(new))
    else:
        lead = jnp.where(moving_up, jnp.ceil(new + half_width) - 1, jnp.floor(new - half_width))
    lead = lead.astype(jnp.int32)
    others = [a for a in range(3) if a != axis]
    sizes = {0: 2, 1: 3, 2: 2}
    ca, ma = _span(lo[others[0]], hi[others[0]], sizes[others[0]])
    cb, mb = _span(lo[others[1]], hi[others[1]], sizes[others[1]])
    ga, gb = jnp.meshgrid(ca, cb, indexing="ij")
    mask = (ma[:, None] & mb[None, :]).reshape(-1)
    cols = {axis: jnp.broadcast_to(lead, ga.shape), others[0]: ga, others[1]: gb}
    cells = jnp.stack([cols[0], cols[1], cols[2]], axis=-1).reshape(-1, 3)
    hit = (delta != 0) & jnp.any(solid_at(grid, cells) & mask)
    if axis == 1:
        stop = jnp.where(moving_up, lead - height - _GAP, lead + 1.0)
    else:
        stop = jnp.where(moving_up, lead - half_width - _GAP, lead + 1.0 + half_width + _GAP)
    return pos.at[axis].set(jnp.where(hit, stop, new)), hit


def move_box(
    grid: jax.Array, pos: jax.Array, delta: jax.Array, half_width: float, height: float
) -> tuple[jax.Array, jax.Array]:
    """Move a box (feet centre `pos`) by `delta`, y first then x then z, as Minecraft does.

    Returns the new position and per-axis collision flags (3,) bool; `hit[1] & delta[1] < 0` means
    the box landed on a block.
    """
    pos, hy = _sweep_axis(grid, pos, delta[1], 1, half_width, height)
    pos, hx = _sweep_axis(grid, pos, delta[0], 0, half_width, height)
    pos, hz = _sweep_axis(grid, pos, delta[2], 2, half_width, height)
    return pos, jnp.stack([hx, hy, hz])


def heading(yaw_degrees: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Horizontal unit vectors (x, z) forward and to the right for a yaw (MC: yaw 0 looks +z)."""
    r = jnp.deg2rad(yaw_degrees)
    s, c = jnp.sin(r), jnp.cos(r)
    return jnp.stack([-s, c]), jnp.stack([-c, -s])


def look_vector(yaw_degrees: jax.Array, pitch_degrees: jax.Array) -> jax.Array:
    """Unit view direction (3,) for a yaw and pitch (positive pitch looks down)."""
    y, p = jnp.deg2rad(yaw_degrees), jnp.deg2rad(pitch_degrees)
    cp = jnp.cos(p)
    return jnp.stack([-jnp.sin(y) * cp, -jnp.sin(p), jnp.cos(y) * cp])


def yaw_pitch_towards(src: jax.Array, dst: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Yaw and pitch (degrees) that look from point `src` to point `dst`."""
    d = dst - src
    yaw = jnp.rad2deg(jnp.arctan2(-d[0], d[2]))
    pitch = jnp.rad2deg(jnp.arctan2(-d[1], jnp.sqrt(d[0] ** 2 + d[2] ** 2) + 1e-9))
    return yaw, pitch


def wrap_degrees(a: jax.Array) -> jax.Array:
    """Angle wrapped into [-180, 180)."""
    return (a + 180.0) % 360.0 - 180.0


def vertical_motion(vy: jax.Array, gravity: jax.Array) -> jax.Array:
    """MC's vertical update after a move: gravity then drag, with the fall speed capped."""
    return jnp.maximum((vy - gravity) * const.AIR_DRAG, -const.MAX_FALL_SPEED)

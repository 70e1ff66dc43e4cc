"""Box motion against solid blocks: axis-separated sweeps that read only the cells at the box's
leading face, so a body never enters a solid block (moves per tick stay below one block)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from sims import constants as const
from sims.fusion import fence

_EPS = 1e-4  # cells a box edge merely touches are not overlapped
_GAP = 1e-3  # a blocked box stops this far short of the block face
MAX_STEP = 0.45  # blocks a body may move horizontally per tick, so the 3x3 column window covers it


def column_window(columns: jax.Array, pos: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The 3x3 solid-column bit masks around `pos` (uint32 (3, 3), from the world's (X, Z)
    `columns`, `sims.grid.solid_columns`) and the window's corner cell (x, z). One 9-element
    slice serves every collision test of a tick."""
    X, Z = columns.shape
    bx = jnp.floor(pos[0]).astype(jnp.int32)
    bz = jnp.floor(pos[2]).astype(jnp.int32)
    ox, oz = jnp.clip(bx - 1, 0, X - 3), jnp.clip(bz - 1, 0, Z - 3)
    window = jax.lax.dynamic_slice(columns, (ox, oz), (3, 3)).astype(jnp.uint32)
    return window, jnp.stack([ox, oz])


def _y_bits(lo: jax.Array, hi: jax.Array) -> jax.Array:
    """uint32 mask of the y cells lo..hi (clipped to 0..31)."""
    lo = jnp.clip(lo, 0, 32).astype(jnp.uint32)
    hi = jnp.clip(hi + 1, 0, 31).astype(jnp.uint32)
    one = jnp.uint32(1)
    upto = jnp.where(hi >= 31, jnp.uint32(0x7FFFFFFF), jnp.left_shift(one, hi) - one)
    below = jnp.left_shift(one, jnp.minimum(lo, 31)) - one
    return jnp.where(lo >= hi, jnp.uint32(0), upto & ~below)


def _any_solid(cols, origin, xs, xmask, zs, zmask, ylo, yhi):
    """Whether any cell (x in xs where xmask) x (z in zs where zmask) x (y in ylo..yhi) is solid.
    Cells outside the grid's sides or below its floor count as solid, above its top as air.
    Written out over the 3 x 3 window's slots and fenced once: four small `any` reduces per
    call cost a kernel each."""
    rx, rz = xs - origin[0], zs - origin[1]
    ybits = _y_bits(ylo, yhi)

    def selected(r, mask, slot):
        return functools.reduce(jnp.logical_or, [mask[i] & (r[i] == slot) for i in range(len(r))])

    def outside(r, mask):
        return functools.reduce(
            jnp.logical_or, [mask[i] & ((r[i] < 0) | (r[i] > 2)) for i in range(len(r))]
        )

    xsel = [selected(rx, xmask, s) for s in range(3)]
    zsel = [selected(rz, zmask, s) for s in range(3)]
    hits = [xsel[i] & zsel[j] & ((cols[i, j] & ybits) != 0) for i in range(3) for j in range(3)]
    hit = functools.reduce(jnp.logical_or, hits) | outside(rx, xmask) | outside(rz, zmask)
    return fence(hit | (ylo < 0))


def _span(lo: jax.Array, hi: jax.Array, n: int) -> tuple[jax.Array, jax.Array]:
    """The first `n` cells from floor(lo), and which of them the interval [lo, hi] overlaps."""
    first = jnp.floor(lo + _EPS).astype(jnp.int32)
    last = jnp.floor(hi - _EPS).astype(jnp.int32)
    cells = first + jnp.arange(n, dtype=jnp.int32)
    return cells, cells <= last


def _sweep_axis(cols, origin, pos, delta, axis, half_width, height):
    """Move `pos` by `delta` along one axis, stopping at the first solid block: (pos, hit)."""
    new = pos[axis] + delta
    up = delta > 0
    if axis == 1:
        lead = jnp.where(up, jnp.ceil(new + height) - 1, jnp.floor(new)).astype(jnp.int32)
        xs, xm = _span(pos[0] - half_width, pos[0] + half_width, 2)
        zs, zm = _span(pos[2] - half_width, pos[2] + half_width, 2)
        hit = (delta != 0) & _any_solid(cols, origin, xs, xm, zs, zm, lead, lead)
        stop = jnp.where(up, lead - height - _GAP, lead + 1.0)
    else:
        lead = jnp.where(up, jnp.ceil(new + half_width) - 1, jnp.floor(new - half_width))
        lead = lead.astype(jnp.int32)
        other = 2 - axis
        os_, om = _span(pos[other] - half_width, pos[other] + half_width, 2)
        ylo = jnp.floor(pos[1] + _EPS).astype(jnp.int32)
        yhi = jnp.floor(pos[1] + height - _EPS).astype(jnp.int32)
        one = jnp.ones((1,), bool)
        if axis == 0:
            hit = _any_solid(cols, origin, lead[None], one, os_, om, ylo, yhi)
        else:
            hit = _any_solid(cols, origin, os_, om, lead[None], one, ylo, yhi)
        hit = (delta != 0) & hit
        stop = jnp.where(up, lead - half_width - _GAP, lead + 1.0 + half_width + _GAP)
    return pos.at[axis].set(jnp.where(hit, stop, new)), hit


def move_box(
    columns: jax.Array, pos: jax.Array, delta: jax.Array, half_width: float, height: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Move a box (feet centre `pos`) by `delta`, y first then x then z, as Minecraft does,
    against the solid cells of the (X, Z) column masks `columns` (`sims.grid.solid_columns`).

    Horizontal steps are clipped to MAX_STEP. Returns the new position and per-axis collision
    flags (3,) bool; `hit[1] & (delta[1] < 0)` means the box landed on a block.
    """
    cols, origin = column_window(columns, pos)
    delta = jnp.stack(
        [jnp.clip(delta[0], -MAX_STEP, MAX_STEP), delta[1], jnp.clip(delta[2], -MAX_STEP, MAX_STEP)]
    )
    pos, hy = _sweep_axis(cols, origin, pos, delta[1], 1, half_width, height)
    pos, hx = _sweep_axis(cols, origin, pos, delta[0], 0, half_width, height)
    pos, hz = _sweep_axis(cols, origin, pos, delta[2], 2, half_width, height)
    return pos, jnp.stack([hx, hy, hz])


def length(v: jax.Array, axis: int = -1, keepdims: bool = False) -> jax.Array:
    """Euclidean length over a short axis as a sum of squares, materialised (`fence`)."""
    parts = jnp.moveaxis(v, axis, 0)
    total = parts[0] * parts[0]
    for i in range(1, v.shape[axis]):
        total = total + parts[i] * parts[i]
    out = fence(jnp.sqrt(total))
    return jnp.expand_dims(out, axis) if keepdims else out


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


def arctan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """`jnp.arctan2` to about 2 ulp in float32, in vectorizable arithmetic: XLA:CPU calls libm's
    scalar atan2 (~30 ns a value, ~0.12 ms for a batch of 4096 worlds; this takes ~2 ns).
    Cephes' atanf: reduce to |u| <= tan(pi/8), then an odd polynomial of degree 9."""
    ax, ay = jnp.abs(x), jnp.abs(y)
    big, small = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    t = jnp.where(big > 0, small / jnp.where(big > 0, big, 1.0), 0.0)  # in [0, 1]
    reduced = t > 0.41421356237309503  # tan(pi/8)
    u = jnp.where(reduced, (t - 1.0) / (t + 1.0), t)
    z = u * u
    poly = (((8.05374449538e-2 * z - 1.38776856032e-1) * z + 1.99777106478e-1) * z
            - 3.33329491539e-1) * z * u + u
    r = jnp.where(reduced, 0.7853981633974483 + poly, poly)
    r = jnp.where(ay > ax, 1.5707963267948966 - r, r)
    r = jnp.where(jnp.signbit(x), 3.141592653589793 - r, r)
    return jnp.where(jnp.signbit(y), -r, r)


def yaw_pitch_towards(src: jax.Array, dst: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Yaw and pitch (degrees) that look from point `src` to point `dst`."""
    d = dst - src
    yaw = jnp.rad2deg(arctan2(-d[0], d[2]))
    pitch = jnp.rad2deg(arctan2(-d[1], jnp.sqrt(d[0] ** 2 + d[2] ** 2) + 1e-9))
    return yaw, pitch


def wrap_degrees(a: jax.Array) -> jax.Array:
    """Angle wrapped into [-180, 180] (a floor, not `%`: XLA:CPU's float remainder is a libm
    call)."""
    return a - 360.0 * jnp.floor((a + 180.0) / 360.0)


def vertical_motion(vy: jax.Array, gravity: jax.Array) -> jax.Array:
    """MC's vertical update after a move: gravity then drag, with the fall speed capped."""
    return jnp.maximum((vy - gravity) * const.AIR_DRAG, -const.MAX_FALL_SPEED)

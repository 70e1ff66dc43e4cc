"""Pictures of one world: a top-down map, a side elevation, a ray-cast first-person view, GIFs.

Every function takes one unbatched `World` (index a batch first) and returns an RGB `uint8` image
(H, W, 3). Rendering is for people, off the simulation's hot path: the map is drawn with numpy, the
first-person view casts one voxel ray per pixel with a jitted, vmapped DDA.

Map orientation: columns are x (growing to the right), rows are z (growing downward), seen from
above; so yaw 0 (looking +z) points down the image.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from sims import constants
from sims.physics import look_vector
from sims.ray import ray_box
from sims.state import World

# RGB per block id (air is never drawn: the map shows the top non-air block of each column).
BLOCK_COLOURS = np.array(
    [
        (0, 0, 0),  # AIR
        (95, 159, 53),  # GRASS
        (134, 96, 67),  # DIRT
        (125, 125, 125),  # STONE
        (102, 76, 40),  # LOG
        (40, 95, 30),  # LEAVES
        (196, 160, 100),  # PLANKS
        (170, 60, 30),  # DOOR
        (45, 45, 60),  # WALL
    ],
    np.uint8,
)
MOB_COLOURS = np.array([(235, 235, 225), (0, 150, 150), (160, 255, 60)], np.uint8)  # by MobType
AGENT_COLOUR = np.array((255, 40, 200), np.uint8)
ARROW_COLOUR = np.array((230, 20, 20), np.uint8)
DROP_COLOUR = np.array((255, 215, 0), np.uint8)
SKY_COLOUR = np.array((150, 200, 255), np.uint8)
UNPLACED_COLOUR = np.array((255, 255, 255), np.uint8)

# Labels of the first-person view: 0 sky, block ids 1..N_BLOCKS-1, then entities.
LABEL_SKY = 0
LABEL_MOB = 100  # + MobType
LABEL_ARROW = 110
LABEL_DROP = 120

_ARROW_HALF = 0.1  # arrow box half size in the first-person view, blocks (choice)
_DROP_HALF = 0.125  # dropped item box half size (MC item entities are 0.25 wide)


def _to_numpy(x: object) -> object:
    if isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
        return x  # typed keys have no numpy form
    return np.asarray(x)


def _host(world: World) -> World:
    return jax.tree.map(_to_numpy, world)


def _check_unbatched(world: World) -> None:
    if np.ndim(world.grid) != 3:
        raise ValueError(
            f"render: expected one world (grid of rank 3), got grid shape {np.shape(world.grid)}; "
            "index the batch first, e.g. jax.tree.map(lambda a: a[0], worlds)"
        )


def top_blocks(grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per (x, z) column: the highest non-air block's id and its height (-1: empty column)."""
    solid = grid != constants.Block.AIR
    Y = grid.shape[1]
    top_from_above = np.argmax(solid[:, ::-1, :], axis=1)
    height = np.where(solid.any(axis=1), Y - 1 - top_from_above, -1)
    ids = np.take_along_axis(grid, np.clip(height, 0, Y - 1)[:, None, :], axis=1)[:, 0, :]
    return np.where(height >= 0, ids, constants.Block.AIR).astype(np.int32), height


def _disc(img: np.ndarray, centre_px: np.ndarray, radius_px: float, colour: np.ndarray) -> None:
    rows, cols = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    inside = (cols + 0.5 - centre_px[0]) ** 2 + (rows + 0.5 - centre_px[1]) ** 2 <= radius_px**2
    img[inside] = colour


def _segment(
    img: np.ndarray, a: np.ndarray, b: np.ndarray, colour: np.ndarray, width: float
) -> None:
    """Draw a thick segment from pixel point a to b (x, y) by stamping discs along it."""
    length = float(np.linalg.norm(b - a))
    for t in np.linspace(0.0, 1.0, max(2, int(length * 2) + 1)):
        _disc(img, a + t * (b - a), width / 2, colour)


def _square(img: np.ndarray, centre_px: np.ndarray, half_px: float, colour: np.ndarray) -> None:
    r0 = int(np.clip(np.floor(centre_px[1] - half_px), 0, img.shape[0]))
    r1 = int(np.clip(np.ceil(centre_px[1] + half_px), 0, img.shape[0]))
    c0 = int(np.clip(np.floor(centre_px[0] - half_px), 0, img.shape[1]))
    c1 = int(np.clip(np.ceil(centre_px[0] + half_px), 0, img.shape[1]))
    img[r0:r1, c0:c1] = colour


def map_image(
    world: World,
    scale: int = 8,
    blueprint: Sequence[tuple[int, int, int, int]] | None = None,
) -> np.ndarray:
    """Top-down RGB map (Z*scale, X*scale, 3): each column's top block coloured by id and shaded by
    height, the agent as a disc with a heading arrow, mobs by type, arrows, dropped items. With
    `blueprint` ((x, y, z, block) rows), blueprint cells not yet holding their block are
    outlined."""
    _check_unbatched(world)
    if scale < 2:
        raise ValueError(f"map_image: scale must be >= 2 pixels per block, got {scale}")
    w = _host(world)
    ids, height = top_blocks(w.grid)
    Y = w.grid.shape[1]
    shade = np.where(height >= 0, 0.55 + 0.45 * (height + 1) / Y, 1.0)
    cells = (BLOCK_COLOURS[ids].astype(np.float32) * shade[..., None]).astype(np.uint8)
    img = np.repeat(np.repeat(cells.transpose(1, 0, 2), scale, axis=0), scale, axis=1)

    def px(pos: np.ndarray) -> np.ndarray:  # world (x, z) -> pixel (col, row)
        return np.array([pos[0] * scale, pos[2] * scale], np.float64)

    if blueprint:
        for x, y, z, block in blueprint:
            if w.grid[x, y, z] != block:
                r0, c0 = z * scale, x * scale
                img[r0, c0 : c0 + scale] = UNPLACED_COLOUR
                img[r0 + scale - 1, c0 : c0 + scale] = UNPLACED_COLOUR
                img[r0 : r0 + scale, c0] = UNPLACED_COLOUR
                img[r0 : r0 + scale, c0 + scale - 1] = UNPLACED_COLOUR
    for alive, pos, item in zip(w.drops.alive, w.drops.pos, w.drops.item, strict=True):
        if alive:
            _square(img, px(pos), max(1.0, 0.2 * scale), DROP_COLOUR)
            _square(
                img, px(pos), max(0.5, 0.1 * scale), BLOCK_COLOURS[int(item) % constants.N_BLOCKS]
            )
    for alive, kind, pos in zip(w.mobs.alive, w.mobs.kind, w.mobs.pos, strict=True):
        if alive:
            _disc(
                img,
                px(pos),
                max(1.0, constants.MOB_HALF_WIDTH * scale * 1.3),
                MOB_COLOURS[int(kind)],
            )
    for alive, pos, vel in zip(w.arrows.alive, w.arrows.pos, w.arrows.vel, strict=True):
        if alive:
            speed = float(np.hypot(vel[0], vel[2]))
            tail = pos - np.array([vel[0], 0, vel[2]]) / max(speed, 1e-6) * 0.6
            _segment(img, px(tail), px(pos), ARROW_COLOUR, max(1.0, 0.12 * scale))
    agent = w.agent
    yaw = np.deg2rad(float(agent.yaw))
    forward = np.array([-np.sin(yaw), 0.0, np.cos(yaw)])
    centre = px(agent.pos)
    tip = px(agent.pos + 1.2 * forward)
    side = np.array([forward[2], 0.0, -forward[0]])
    _segment(img, centre, tip, AGENT_COLOUR, max(1.0, 0.15 * scale))
    for s in (1.0, -1.0):
        _segment(
            img,
            tip,
            px(agent.pos + 0.8 * forward + s * 0.3 * side),
            AGENT_COLOUR,
            max(1.0, 0.15 * scale),
        )
    _disc(img, centre, max(1.0, 0.4 * scale), AGENT_COLOUR)
    return img


def elevation_image(world: World, scale: int = 8, start: int = 0) -> np.ndarray:
    """Side view (Y*scale, X*scale, 3) looking along +z: the nearest non-air block of each (x, y)
    row, darker the farther it lies; up is up. Shows walls, doors and roofs that a map hides.
    `start` cuts the world away in front of that z slice (a section through a building)."""
    _check_unbatched(world)
    if not 0 <= start < world.grid.shape[2]:
        depth = world.grid.shape[2]
        raise ValueError(f"elevation_image: start must be in [0, {depth}), got {start}")
    grid = np.asarray(jax.device_get(world.grid))[:, :, start:]
    solid = grid != constants.Block.AIR
    Z = grid.shape[2]
    first = np.argmax(solid, axis=2)  # (X, Y) nearest z
    any_ = solid.any(axis=2)
    ids = np.take_along_axis(grid, first[..., None], axis=2)[..., 0]
    shade = 1.0 - 0.5 * first / max(Z - 1, 1)
    colours = BLOCK_COLOURS[np.where(any_, ids, 0)].astype(np.float32) * shade[..., None]
    colours = np.where(any_[..., None], colours, SKY_COLOUR.astype(np.float32)).astype(np.uint8)
    img = colours.transpose(1, 0, 2)[::-1]  # rows = y from the top down
    return np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)


def camera_rays(
    yaw: jax.Array, pitch: jax.Array, height: int, width: int, fov_degrees: float
) -> jax.Array:
    """Unit ray directions (height, width, 3) of a pinhole camera looking along yaw/pitch."""
    f = look_vector(yaw, pitch)
    y = jnp.deg2rad(yaw)
    right = jnp.stack([-jnp.cos(y), 0.0, -jnp.sin(y)])
    up = jnp.cross(right, f)
    half = jnp.tan(jnp.deg2rad(fov_degrees) / 2)
    u = (2 * (jnp.arange(width) + 0.5) / width - 1) * half * (width / height)
    v = (1 - 2 * (jnp.arange(height) + 0.5) / height) * half
    d = f + u[None, :, None] * right + v[:, None, None] * up
    return d / jnp.linalg.norm(d, axis=-1, keepdims=True)


def _march(
    grid: jax.Array, origin: jax.Array, direction: jax.Array, steps: int
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """DDA from `origin`: (block id, distance, axis of the entered face) of the first non-air cell
    within `steps` cell crossings; block 0 and distance inf when none. Cells outside the grid's
    sides and floor read as WALL, above it as AIR (sims.grid.block_at's convention)."""
    X, Y, Z = grid.shape
    flat = grid.reshape(-1)
    cell = jnp.floor(origin).astype(jnp.int32)
    step = jnp.where(direction >= 0, 1, -1).astype(jnp.int32)
    tiny = jnp.abs(direction) < 1e-9
    inv = 1.0 / jnp.where(tiny, 1.0, jnp.abs(direction))
    t_delta = jnp.where(tiny, 1e9, inv)
    edge = jnp.where(step > 0, cell + 1.0, cell.astype(jnp.float32))
    t_max = jnp.where(tiny, 1e9, jnp.abs(edge - origin) * inv)

    def body(_, carry):
        cell, t_max, found, block, dist, axis_hit = carry
        axis = jnp.argmin(t_max)
        onehot = jnp.arange(3) == axis
        t = t_max[axis]
        cell = cell + jnp.where(onehot, step, 0)
        t_max = t_max + jnp.where(onehot, t_delta, 0.0)
        x, y, z = cell[0], cell[1], cell[2]
        inside = (x >= 0) & (x < X) & (y >= 0) & (y < Y) & (z >= 0) & (z < Z)
        idx = (jnp.clip(x, 0, X - 1) * Y + jnp.clip(y, 0, Y - 1)) * Z + jnp.clip(z, 0, Z - 1)
        here = jnp.where(
            inside,
            flat[idx].astype(jnp.int32),
            jnp.where(y >= Y, constants.Block.AIR, constants.Block.WALL),
        )
        new = (~found) & (here != constants.Block.AIR)
        return (
            cell,
            t_max,
            found | new,
            jnp.where(new, here, block),
            jnp.where(new, t, dist),
            jnp.where(new, axis, axis_hit),
        )

    init = (
        cell,
        t_max,
        jnp.asarray(False),
        jnp.asarray(0, jnp.int32),
        jnp.asarray(jnp.inf, jnp.float32),
        jnp.asarray(0, jnp.int32),
    )
    _, _, _, block, dist, axis = jax.lax.fori_loop(0, steps, body, init)
    return block, dist, axis


def _boxes(world: World) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Every entity as a box: (lo (E, 3), hi (E, 3), alive (E,), label (E,))."""
    heights = jnp.asarray(constants.MOB_HEIGHT, jnp.float32)[world.mobs.kind]
    hw = constants.MOB_HALF_WIDTH
    mob_lo = world.mobs.pos - jnp.asarray([hw, 0.0, hw])
    mob_hi = world.mobs.pos + jnp.stack(
        [jnp.full_like(heights, hw), heights, jnp.full_like(heights, hw)], axis=-1
    )
    a, d = _ARROW_HALF, _DROP_HALF
    lo = jnp.concatenate([mob_lo, world.arrows.pos - a, world.drops.pos - jnp.asarray([d, 0.0, d])])
    hi = jnp.concatenate(
        [mob_hi, world.arrows.pos + a, world.drops.pos + jnp.asarray([d, 2 * d, d])]
    )
    alive = jnp.concatenate([world.mobs.alive, world.arrows.alive, world.drops.alive])
    label = jnp.concatenate(
        [
            LABEL_MOB + world.mobs.kind.astype(jnp.int32),
            jnp.full(world.arrows.alive.shape, LABEL_ARROW, jnp.int32),
            LABEL_DROP + world.drops.item.astype(jnp.int32),
        ]
    )
    return lo, hi, alive, label


def first_person_labels(
    world: World,
    height: int = 48,
    width: int = 64,
    fov_degrees: float = 70.0,
    max_distance: float = 48.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What each pixel of the agent's eye sees: (label (H, W) int32, distance (H, W), face axis
    (H, W) 0/1/2 for x/y/z faces). Labels: 0 sky, block ids, LABEL_MOB + type, LABEL_ARROW,
    LABEL_DROP + item."""
    _check_unbatched(world)
    steps = int(np.ceil(max_distance * np.sqrt(3.0))) + 2
    label, dist, axis = _first_person(world, height, width, float(fov_degrees), steps)
    label = np.asarray(label)
    dist = np.asarray(dist)
    far = dist > max_distance
    return np.where(far, LABEL_SKY, label), np.where(far, np.inf, dist), np.asarray(axis)


def _first_person_impl(world: World, height: int, width: int, fov: float, steps: int):
    eye = world.agent.pos + jnp.asarray([0.0, constants.AGENT_EYE, 0.0])
    rays = camera_rays(world.agent.yaw, world.agent.pitch, height, width, fov).reshape(-1, 3)
    block, dist, axis = jax.vmap(lambda d: _march(world.grid, eye, d, steps))(rays)
    lo, hi, alive, ent_label = _boxes(world)
    per_box = jax.vmap(lambda d: jax.vmap(lambda a, b: ray_box(eye, d, a, b))(lo, hi))(rays)
    per_box = jnp.where(alive[None, :], per_box, jnp.inf)
    nearest = jnp.argmin(per_box, axis=1)
    ent_dist = jnp.min(per_box, axis=1)
    use_ent = ent_dist < dist
    label = jnp.where(use_ent, ent_label[nearest], block)
    dist = jnp.where(use_ent, ent_dist, dist)
    axis = jnp.where(use_ent, 0, axis)
    return (label.reshape(height, width), dist.reshape(height, width), axis.reshape(height, width))


_first_person = jax.jit(_first_person_impl, static_argnums=(1, 2, 3, 4))


def colour_labels(
    label: np.ndarray, distance: np.ndarray, axis: np.ndarray, fog_distance: float = 48.0
) -> np.ndarray:
    """RGB image of a label image: block/entity colours, darker on x and z faces, fading with
    distance toward the sky colour."""
    palette = np.zeros((LABEL_DROP + constants.N_BLOCKS, 3), np.float32)
    palette[: constants.N_BLOCKS] = BLOCK_COLOURS
    palette[LABEL_SKY] = SKY_COLOUR
    palette[LABEL_MOB : LABEL_MOB + len(MOB_COLOURS)] = MOB_COLOURS
    palette[LABEL_ARROW] = ARROW_COLOUR
    palette[LABEL_DROP : LABEL_DROP + constants.N_BLOCKS] = DROP_COLOUR
    rgb = palette[label]
    face = np.array([0.8, 1.0, 0.65], np.float32)[axis]
    is_block = (label > 0) & (label < constants.N_BLOCKS)
    rgb = np.where(is_block[..., None], rgb * face[..., None], rgb)
    fog = np.clip(np.where(np.isfinite(distance), distance, 0.0) / fog_distance, 0, 1) ** 2
    fog = np.where(label == LABEL_SKY, 0.0, 0.6 * fog)
    rgb = rgb * (1 - fog[..., None]) + SKY_COLOUR.astype(np.float32) * fog[..., None]
    return np.clip(rgb, 0, 255).astype(np.uint8)


def first_person_image(
    world: World,
    height: int = 48,
    width: int = 64,
    fov_degrees: float = 70.0,
    max_distance: float = 48.0,
    scale: int = 1,
) -> np.ndarray:
    """The agent's-eye RGB view (height*scale, width*scale, 3), ray-cast through the voxels."""
    label, dist, axis = first_person_labels(world, height, width, fov_degrees, max_distance)
    img = colour_labels(label, dist, axis, fog_distance=max_distance)
    return np.repeat(np.repeat(img, scale, axis=0), scale, axis=1) if scale > 1 else img


def unstack(worlds: World) -> list[World]:
    """A stacked sequence of worlds (leading time axis) as a list of single worlds."""
    n = int(np.shape(worlds.grid)[0]) if np.ndim(worlds.grid) == 4 else 0
    if n == 0:
        raise ValueError(
            f"unstack: expected worlds stacked along axis 0, grid shape {np.shape(worlds.grid)}"
        )
    host = _host(worlds)
    return [jax.tree.map(lambda a, i=i: a[i], host) for i in range(n)]


def episode_frames(worlds: World, view: str = "map", **kwargs: object) -> list[np.ndarray]:
    """One picture per world of a stacked sequence; view is 'map', 'first_person' or 'both'."""
    views = {"map": map_image, "first_person": first_person_image}
    if view not in (*views, "both"):
        raise ValueError(
            f"episode_frames: view must be 'map', 'first_person' or 'both', got {view!r}"
        )
    frames = []
    for w in unstack(worlds):
        if view == "both":
            frames.append(side_by_side([map_image(w), first_person_image(w, scale=3)]))
        else:
            frames.append(views[view](w, **kwargs))
    return frames


def side_by_side(images: Sequence[np.ndarray], gap: int = 4) -> np.ndarray:
    """Images placed left to right on a white background, top-aligned."""
    h = max(i.shape[0] for i in images)
    w = sum(i.shape[1] for i in images) + gap * (len(images) - 1)
    out = np.full((h, w, 3), 255, np.uint8)
    x = 0
    for i in images:
        out[: i.shape[0], x : x + i.shape[1]] = i
        x += i.shape[1] + gap
    return out


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write frames (each (H, W, 3) uint8) as a looping GIF; returns the path."""
    from PIL import Image

    if not frames:
        raise ValueError("save_gif: no frames")
    path = Path(path)
    images = [Image.fromarray(np.asarray(f, np.uint8)) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return path

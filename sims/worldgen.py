"""World generators: flat and walled arenas with obstacles and a pen, and seeded terrain with trees.

Each builds the block grid with comparisons over the grid's coordinates (once per world, never per
step) and returns the grid plus the agent's and the enemy's start.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sims import constants as const
from sims.physics import arctan2

B = const.Block


def coordinates(shape: tuple[int, int, int]) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Broadcastable integer coordinate arrays x (X,1,1), y (1,Y,1), z (1,1,Z)."""
    X, Y, Z = shape
    return (
        jnp.arange(X)[:, None, None],
        jnp.arange(Y)[None, :, None],
        jnp.arange(Z)[None, None, :],
    )


def flat_floor(shape: tuple[int, int, int]) -> jax.Array:
    """Grass at y = 0 everywhere, air above."""
    _, y, _ = coordinates(shape)
    return jnp.broadcast_to(jnp.where(y == 0, B.GRASS, B.AIR), shape).astype(jnp.int8)


def duel_positions(
    key: jax.Array, shape, distance, jitter, margin: float
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Agent and enemy feet positions `distance` apart across the arena centre, and the agent's yaw
    facing the enemy. Both stay `margin` blocks inside the grid's sides."""
    X, _, Z = shape
    k_off, k_ang = jax.random.split(key)
    centre = jnp.asarray([X / 2, Z / 2])
    angle = jax.random.uniform(k_ang, (), minval=-jnp.pi / 6, maxval=jnp.pi / 6)
    offset = jax.random.uniform(k_off, (2,), minval=-jitter, maxval=jitter)
    d = jnp.stack([jnp.cos(angle), jnp.sin(angle)])
    lo, hi = margin, jnp.asarray([X, Z]) - margin
    agent = jnp.clip(centre - d * distance / 2 + offset, lo, hi)
    enemy = jnp.clip(agent + d * distance, lo, hi)
    agent = jnp.floor(agent) + 0.5  # cell centres keep the pen and obstacles aligned
    enemy = jnp.floor(enemy) + 0.5
    diff = enemy - agent
    yaw = jnp.rad2deg(arctan2(-diff[0], diff[1]))  # the one atan2 that observe uses too
    return agent, enemy, yaw


def walled_arena(
    key: jax.Array,
    shape,
    agent_xz: jax.Array,
    enemy_xz: jax.Array,
    n_obstacles: int,
    walls: bool,
    pen: bool,
) -> jax.Array:
    """Flat grass with an optional 3-high wall on the sides, a pen (a 1-block rim around the 3x3
    cells centred on the agent) and obstacle pillars 2 high placed away from both starts."""
    X, Y, Z = shape
    grid = flat_floor(shape)
    x, y, z = coordinates(shape)
    if walls:
        side = (x == 0) | (x == X - 1) | (z == 0) | (z == Z - 1)
        grid = jnp.where(side & (y >= 1) & (y <= 3), B.WALL, grid)
    ax, az = jnp.floor(agent_xz[0]).astype(jnp.int32), jnp.floor(agent_xz[1]).astype(jnp.int32)
    ex, ez = jnp.floor(enemy_xz[0]).astype(jnp.int32), jnp.floor(enemy_xz[1]).astype(jnp.int32)
    if pen:
        ring = (jnp.maximum(jnp.abs(x - ax), jnp.abs(z - az)) == 2) & (y == 1)
        grid = jnp.where(ring, B.WALL, grid)
    if n_obstacles > 0:
        cx, cz = jnp.meshgrid(jnp.arange(X), jnp.arange(Z), indexing="ij")
        near_agent = jnp.maximum(jnp.abs(cx - ax), jnp.abs(cz - az)) <= 3
        near_enemy = jnp.maximum(jnp.abs(cx - ex), jnp.abs(cz - ez)) <= 1
        interior = (cx >= 2) & (cx <= X - 3) & (cz >= 2) & (cz <= Z - 3)
        allowed = (interior & ~near_agent & ~near_enemy).reshape(-1)
        picks = jax.random.choice(
            key, X * Z, (n_obstacles,), replace=False, p=allowed / jnp.sum(allowed)
        )
        column = jnp.zeros(X * Z, bool).at[picks].set(True).reshape(X, 1, Z)
        grid = jnp.where(column & (y >= 1) & (y <= 2), B.WALL, grid)
    return grid.astype(jnp.int8)


def heightmap(key: jax.Array, shape, base: int, amplitude: float) -> jax.Array:
    """Ground height (number of solid cells) per column from a sum of random smooth waves."""
    X, _, Z = shape
    k_f, k_p, k_a = jax.random.split(key, 3)
    n = 4
    freq = jax.random.uniform(k_f, (n, 2), minval=0.15, maxval=0.5)
    phase = jax.random.uniform(k_p, (n,), minval=0.0, maxval=2 * jnp.pi)
    weight = jax.random.uniform(k_a, (n,), minval=0.5, maxval=1.0)
    cx, cz = jnp.meshgrid(jnp.arange(X), jnp.arange(Z), indexing="ij")
    waves = jnp.sin(
        cx[None] * freq[:, 0, None, None] + cz[None] * freq[:, 1, None, None] + phase[:, None, None]
    )
    noise = jnp.sum(weight[:, None, None] * waves, axis=0) / jnp.sum(weight)
    return (base + jnp.round(amplitude * noise)).astype(jnp.int32)


def terrain_with_trees(
    key: jax.Array, shape, site: tuple[int, int, int, int], ground: int, n_trees: int
) -> jax.Array:
    """Hilly grass/dirt/stone terrain, flattened to height `ground` over the rectangle
    `site` = (x0, z0, x1, z1) inclusive, with `n_trees` trees (4 logs, leaves) outside the site."""
    X, Y, Z = shape
    k_h, k_t = jax.random.split(key)
    height = heightmap(k_h, shape, ground, 2.0)
    cx, cz = jnp.meshgrid(jnp.arange(X), jnp.arange(Z), indexing="ij")
    x0, z0, x1, z1 = site
    in_site = (cx >= x0) & (cx <= x1) & (cz >= z0) & (cz <= z1)
    height = jnp.clip(jnp.where(in_site, ground, height), 1, Y - 7)
    x, y, z = coordinates(shape)
    h = height[:, None, :]
    grid = jnp.where(
        y < h - 3, B.STONE, jnp.where(y < h - 1, B.DIRT, jnp.where(y < h, B.GRASS, B.AIR))
    )
    if n_trees > 0:
        margin = (cx >= 2) & (cx <= X - 3) & (cz >= 2) & (cz <= Z - 3)
        near_site = (cx >= x0 - 2) & (cx <= x1 + 2) & (cz >= z0 - 2) & (cz <= z1 + 2)
        allowed = (margin & ~near_site).reshape(-1)
        picks = jax.random.choice(
            k_t, X * Z, (n_trees,), replace=False, p=allowed / jnp.sum(allowed)
        )
        for i in range(n_trees):
            tx, tz = picks[i] // Z, picks[i] % Z
            g = height[tx, tz]
            dx, dz = jnp.abs(x - tx), jnp.abs(z - tz)
            trunk = (dx == 0) & (dz == 0) & (y >= g) & (y <= g + 3)
            crown = ((dx <= 1) & (dz <= 1) & (y >= g + 2) & (y <= g + 3)) | (
                (dx + dz <= 1) & (y == g + 4)
            )
            grid = jnp.where(trunk, B.LOG, jnp.where(crown & (grid == B.AIR), B.LEAVES, grid))
    return grid.astype(jnp.int8)


def ring_walk(x0: int, z0: int, size: int, start: tuple[int, int] | None = None
              ) -> list[tuple[int, int]]:
    """The (x, z) cells on the rim of the square [x0, x0+size) x [z0, z0+size), in the order
    of a walk around it: along the -z side, then +x, +z and -x; each next to the one before.
    The walk begins at rim cell `start` (default its corner (x0, z0))."""
    if size == 1:
        return [(x0, z0)]
    last = size - 1
    front = [(x0 + i, z0) for i in range(last)]
    right = [(x0 + last, z0 + i) for i in range(last)]
    back = [(x0 + last - i, z0 + last) for i in range(last)]
    left = [(x0, z0 + last - i) for i in range(last)]
    walk = front + right + back + left
    if start is None:
        return walk
    if start not in walk:
        raise ValueError(f"ring_walk: start {start} is not on the rim of the {size}x{size} "
                         f"square at ({x0}, {z0})")
    i = walk.index(start)
    return walk[i:] + walk[:i]


def house_blueprint(
    x0: int, y0: int, z0: int, size: int = 5, wall_height: int = 2, roof: bool = True
) -> tuple[tuple[int, int, int, int], ...]:
    """A planks house on the square [x0, x0+size) x [z0, z0+size) on y0: walls with a two-high
    door in the middle of the -z wall (one entry, its lower cell; the cell above is the door's),
    then a roof laid from the rim inward, so every block touches one placed before it (or the
    ground). Each layer and each roof ring goes around the house (`ring_walk`), so the next
    block is beside the last and a builder never has to cross the house to reach it. The roof's
    rim ends above the door and each inner ring begins behind it: the inner blocks are placed
    from inside, and the builder walks in straight through the door from where the rim ended."""
    out = []
    door = (x0 + size // 2, y0, z0)
    door_top = (door[0], y0 + 1, z0)
    for dy in range(wall_height):
        for x, z in ring_walk(x0, z0, size):
            if (x, y0 + dy, z) == door_top:
                continue
            block = B.DOOR if (x, y0 + dy, z) == door else B.PLANKS
            out.append((x, y0 + dy, z, int(block)))
    if roof:
        top = y0 + wall_height
        for depth in range((size + 1) // 2):
            side = size - 2 * depth
            # the rim starts just past the door's column (so it ends above the door), an inner
            # ring at the door's column (behind the door)
            start = (door[0] + (depth == 0), z0 + depth) if side > 1 else None
            for x, z in ring_walk(x0 + depth, z0 + depth, side, start):
                out.append((x, top, z, int(B.PLANKS)))
    return tuple(out)

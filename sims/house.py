"""House building (Experiment 4): blueprint legality, the face to aim at, the nearest-block scan
(the sims side of the thesis's Find node), and the observations a house-building tree reads.

`observe(world, params)` returns `sims.observe`'s dict plus the keys of `house_obs_keys()`. The
fight scenarios never call it, so they pay nothing for these scans.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from sims import constants as const
from sims.agent import eye
from sims.grid import block_at, solid_columns, unflat_index
from sims.lookup import take
from sims.observe import observe as base_observe
from sims.physics import arctan2, length, look_vector, wrap_degrees
from sims.ray import cast
from sims.state import Params, World
from sims.step import agent_box
from sims.validate import ScenarioError

B = const.Block
_NORMALS = ((-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1))  # face ids 1..6
_OPPOSITE = (0, 2, 1, 4, 3, 6, 5)  # face id -> the opposite face's id
_FAR_KEY = 127  # int8 "no block of the kind in this column" in the nearest-block scan


class BlueprintError(ScenarioError):
    """A blueprint that cannot be built in its order (raised when the scenario is made)."""


def site(
    blueprint: Sequence[tuple[int, int, int, int]], grid_shape: tuple[int, int, int]
) -> tuple[tuple[int, int, int, int], int, tuple[float, float, float]]:
    """(x0, z0, x1, z1) inclusive terrain rectangle flattened for the blueprint (its footprint with
    2 cells around and 4 on the -z side, where the agent starts), the ground height (the lowest y
    of the blueprint: the cells below are solid) and the agent's start (feet)."""
    if blueprint:
        xs = [b[0] for b in blueprint]
        zs = [b[2] for b in blueprint]
        ground = min(b[1] for b in blueprint)
        lo_x, hi_x, lo_z, hi_z = min(xs), max(xs), min(zs), max(zs)
    else:
        lo_x, lo_z, ground = grid_shape[0] // 2, grid_shape[2] // 2, 4
        hi_x, hi_z = lo_x + 4, lo_z + 4
    rect = (lo_x - 2, lo_z - 4, hi_x + 2, hi_z + 2)
    start = ((lo_x + hi_x + 1) / 2, float(ground), lo_z - 2.5)
    return rect, ground, start


def check_blueprint(
    blueprint: Sequence[tuple[int, int, int, int]],
    grid_shape: tuple[int, int, int],
    ground: int,
    name: str = "blueprint",
) -> None:
    """Raise BlueprintError naming the block when the blueprint cannot be built in its order: a
    repeated cell, a block below `ground`, a door without a free cell above or a solid block
    below, or a block whose turn comes before any solid neighbour (the ground under `ground`'s
    layer, or an earlier blueprint block that is not a door) it could be placed against."""
    Y = grid_shape[1]
    seen: dict[tuple[int, int, int], int] = {}
    door_cells: set[tuple[int, int, int]] = set()
    for i, entry in enumerate(blueprint):
        x, y, z, b = (int(v) for v in entry)
        here = (x, y, z)
        kind = B(b).name if b in set(B) else f"block id {b}"
        what = f"{name}: blueprint block {i} at {here} ({kind})"
        if here in seen:
            raise BlueprintError(f"{what} repeats blueprint block {seen[here]}'s cell")
        if here in door_cells:
            raise BlueprintError(f"{what} is the upper half of an earlier door")
        if y < ground:
            raise BlueprintError(f"{what} lies below the ground (y={ground})")
        solid_earlier = {c for c, j in seen.items() if blueprint[j][3] != B.DOOR}
        on_ground = y == ground
        below = (x, y - 1, z)
        if b == B.DOOR:
            top = (x, y + 1, z)
            if y + 1 >= Y:
                raise BlueprintError(f"{what}: its upper half would leave the grid (height {Y})")
            if top in seen:
                raise BlueprintError(
                    f"{what}: its upper half {top} is blueprint block {seen[top]}'s cell"
                )
            if not (on_ground or below in solid_earlier):
                raise BlueprintError(f"{what} needs the ground or an earlier solid block below")
            door_cells.add(top)
        neighbours = [(x + dx, y + dy, z + dz) for dx, dy, dz in _NORMALS]
        if not (on_ground or any(c in solid_earlier for c in neighbours)):
            raise BlueprintError(
                f"{what} is illegal in this order: its turn comes before any solid neighbour "
                "(the ground or an earlier blueprint block) it could be placed against"
            )
        seen[here] = i


@struct.dataclass
class Nearest:
    """The nearest block of a kind found by `nearest_block`."""

    found: jax.Array  # bool ()
    cell: jax.Array  # i32 (3,) its cell, -1 when none
    distance: jax.Array  # f32 () from the point to the cell's centre, NO_DISTANCE when none


def _check_kind(kind: object) -> None:
    if isinstance(kind, (int, np.integer)) and not 0 <= int(kind) < const.N_BLOCKS:
        raise ValueError(f"unknown block kind {kind!r}; kinds are {[b.name for b in B]}")


def nearest_block(
    grid: jax.Array, point: jax.Array, kind: int | jax.Array, radius: int = const.FIND_RADIUS
) -> Nearest:
    """The nearest cell holding block `kind` within `radius` cells (Euclidean, between cells) of
    the cell containing `point` (e.g. the eye): the Find scan. A per-column reduction in int8
    (an unrolled min over the grid's rows), then one min over the columns of a packed key."""
    _check_kind(kind)
    X, Y, Z = grid.shape
    c = jnp.floor(point).astype(jnp.int32)
    # row key: 2 |dy| + (row below the point's cell); a column's min gives its nearest row
    ys = jnp.arange(Y, dtype=jnp.int32)
    row_key = (2 * jnp.abs(ys - c[1]) + (ys < c[1])).astype(jnp.int8)
    match = grid == jnp.asarray(kind, grid.dtype)
    col = jnp.full((X, Z), _FAR_KEY, jnp.int8)
    for y in range(Y):  # XLA:CPU runs a reduce over the middle axis far slower
        col = jnp.minimum(col, jnp.where(match[:, y, :], row_key[y], jnp.int8(_FAR_KEY)))
    col = col.astype(jnp.int32)
    dy = col >> 1
    xs = jnp.arange(X, dtype=jnp.int32)
    zs = jnp.arange(Z, dtype=jnp.int32)
    far = radius * radius + 1
    d2 = ((xs - c[0]) ** 2)[:, None] + ((zs - c[2]) ** 2)[None, :] + dy * dy
    d2 = jnp.where(col < _FAR_KEY, jnp.minimum(d2, far), far)
    # one min over (distance, row key, column) packed into an int32 (argmin costs far more)
    cbits = (X * Z - 1).bit_length()
    if far.bit_length() + 7 + cbits > 31:
        raise ValueError(f"nearest_block: grid {grid.shape} with radius {radius} is too large")
    flat = xs[:, None] * Z + zs[None, :]
    best = jnp.min((d2 << (7 + cbits)) | (col << cbits) | flat)
    found = (best >> (7 + cbits)) < far
    k = (best >> cbits) & 127
    column = best & ((1 << cbits) - 1)
    y = jnp.where((k & 1) == 1, c[1] - (k >> 1), c[1] + (k >> 1))
    cell = jnp.stack([column // Z, y, column % Z])
    distance = length(cell.astype(jnp.float32) + 0.5 - point)
    return Nearest(
        found=found,
        cell=jnp.where(found, cell, -1).astype(jnp.int32),
        distance=jnp.where(found, distance, const.NO_DISTANCE).astype(jnp.float32),
    )


def next_target(world: World, params: Params) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(has one, cell (3,), block id) of the first unplaced blueprint block."""
    done = world.blueprint_done
    first = jnp.argmin(done)
    index = params.blueprint_cells[first]
    has = (index >= 0) & ~done[first]
    return has, unflat_index(world.grid, jnp.maximum(index, 0)), params.blueprint_blocks[first]


def built_up_to(world: World, params: Params, count: jax.Array) -> World:
    """`world` with its first `count` blueprint blocks already in place (a door with its upper
    half), except solid ones the agent's body overlaps: missions that start part-way through
    the house, so training visits every stage of it (roof blocks included)."""
    grid = world.grid
    X, Y, Z = grid.shape
    cells, blocks = params.blueprint_cells, params.blueprint_blocks
    n = cells.shape[0]
    cell3 = unflat_index(grid, jnp.maximum(cells, 0))
    lo, hi = agent_box(world.agent)
    c = cell3.astype(jnp.float32)
    eps = 1e-4
    overlaps = jnp.all((lo < c + 1.0 - eps) & (c < hi - eps), axis=-1)
    door = blocks == B.DOOR
    put = (jnp.arange(n) < count) & (cells >= 0) & ~world.blueprint_done & (door | ~overlaps)
    flat = grid.reshape(-1)
    index = jnp.where(put, cells, X * Y * Z)  # out of range: dropped
    flat = flat.at[index].set(blocks.astype(grid.dtype), mode="drop")
    upper = jnp.where(put & door & (cell3[:, 1] + 1 < Y), cells + Z, X * Y * Z)
    flat = flat.at[upper].set(jnp.asarray(B.DOOR, grid.dtype), mode="drop")
    grid = flat.reshape(grid.shape)
    return world.replace(grid=grid, columns=solid_columns(grid),
                         blueprint_done=world.blueprint_done | put)


def support_face(
    grid: jax.Array, cell: jax.Array, point: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The face to aim at to place a block into `cell`: (support cell (3,), face id on it
    (constants.FACE_NORMALS, 0: no non-air neighbour inside the grid), the face's centre (3,)).
    Among the neighbours, faces `point` (the eye) lies in front of come first, then the nearest."""
    shape = grid.shape
    normals = jnp.asarray(_NORMALS, jnp.int32)
    blocks = block_at(grid, cell[None, :] + normals)  # one gather of the six neighbours
    best = jnp.float32(2e8)
    face = jnp.int32(0)
    centre = [cell[a] + 0.5 for a in range(3)]
    support = [cell[a] for a in range(3)]
    # six candidates as scalars and a select chain: (6, 3) arrays vectorize badly under vmap
    for k, n in enumerate(_NORMALS):
        axis = int(np.flatnonzero(n)[0])
        side = n[axis]
        nb = cell[axis] + side
        usable = (nb >= 0) & (nb < shape[axis]) & (blocks[k] != B.AIR)  # the ray stops at non-air
        here = [cell[a] + 0.5 + (0.5 * side if a == axis else 0.0) for a in range(3)]
        rel = [point[a] - here[a] for a in range(3)]
        in_front = rel[axis] * -side > 0  # the support's face looks toward the cell and the eye
        score = rel[0] ** 2 + rel[1] ** 2 + rel[2] ** 2
        score = score + jnp.where(in_front, 0.0, 1e4) + jnp.where(usable, 0.0, 1e8)
        better = score < best
        best = jnp.where(better, score, best)
        face = jnp.where(better, _OPPOSITE[k + 1], face)
        centre = [jnp.where(better, here[a], centre[a]) for a in range(3)]
        support = [jnp.where(better, nb if a == axis else cell[a], support[a]) for a in range(3)]
    ok = best < 1e8
    face = jnp.where(ok, face, 0).astype(jnp.int32)
    centre = jnp.where(ok, jnp.stack(centre), cell.astype(jnp.float32) + 0.5)
    return jnp.where(ok, jnp.stack(support), -1).astype(jnp.int32), face, centre


def footprint(params: Params, grid_shape: tuple[int, int, int]) -> tuple[jax.Array, jax.Array]:
    """The blueprint's lowest and highest cells, (x, ground y, z) and (x, top y, z), i32 (3,)."""
    cells = params.blueprint_cells
    flat = jnp.maximum(cells, 0)
    Y, Z = grid_shape[1], grid_shape[2]
    xyz = jnp.stack([flat // (Y * Z), (flat // Z) % Y, flat % Z], axis=-1)
    real = (cells >= 0)[:, None]
    big = jnp.int32(1 << 20)
    lo = jnp.min(jnp.where(real, xyz, big), axis=0)
    hi = jnp.max(jnp.where(real, xyz, -big), axis=0)
    return lo.astype(jnp.int32), hi.astype(jnp.int32)


def rim_normal(cell: jax.Array, lo: jax.Array, hi: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The outward (dx, dz) of a cell on the footprint's rim (the x sides first), (0, 0) inside."""
    x, z = cell[0], cell[2]
    dx = jnp.where(x == lo[0], -1.0, jnp.where(x == hi[0], 1.0, 0.0))
    dz = jnp.where(dx != 0, 0.0, jnp.where(z == lo[2], -1.0, jnp.where(z == hi[2], 1.0, 0.0)))
    return dx, dz


def door_cell(params: Params, grid_shape: tuple[int, int, int]) -> jax.Array:
    """The blueprint's (first) door cell, i32 (3,); -1s when it has none."""
    door = (params.blueprint_blocks == B.DOOR) & (params.blueprint_cells >= 0)
    index = params.blueprint_cells[jnp.argmax(door)]
    Y, Z = grid_shape[1], grid_shape[2]
    cell = jnp.stack([index // (Y * Z), (index // Z) % Y, index % Z])
    return jnp.where(jnp.any(door), cell, -1).astype(jnp.int32)


def stand_point(params: Params, grid_shape: tuple[int, int, int], cell: jax.Array) -> jax.Array:
    """Where to stand (feet on the house's ground, (3,)) to place a block into blueprint `cell`
    with a clear view of its support face: `STAND_OFF` outside the footprint's rim for a rim
    cell (walls, the roof's edge: along a wall the blocks already placed hide the face), under
    the cell for an inner one (the roof's middle, placed from below)."""
    lo, hi = footprint(params, grid_shape)
    dx, dz = rim_normal(cell, lo, hi)
    centre = cell.astype(jnp.float32) + 0.5
    return jnp.stack([centre[0] + const.STAND_OFF * dx, lo[1].astype(jnp.float32),
                      centre[2] + const.STAND_OFF * dz])


DOOR_LANE = 0.2
"""`route`: feet within this many blocks of the door's centre line walk through it (the door is
1 wide, the agent 2 x AGENT_HALF_WIDTH, so it clears both posts)."""


def _interior(p: jax.Array, lo: jax.Array, hi: jax.Array) -> jax.Array:
    """Feet inside the walls (the footprint less its rim), horizontally."""
    return ((p[0] >= lo[0] + 1) & (p[0] <= hi[0]) & (p[2] >= lo[2] + 1) & (p[2] <= hi[2]))


def walls_closed(world: World, params: Params, grid_shape: tuple[int, int, int]) -> jax.Array:
    """Every blueprint block of the ground layer is placed: the walls close the footprint but
    for the door (before, a gap may be the shorter way in or out)."""
    cells = params.blueprint_cells
    Y, Z = grid_shape[1], grid_shape[2]
    y = (jnp.maximum(cells, 0) // Z) % Y
    lo, _ = footprint(params, grid_shape)
    ground = (cells >= 0) & (y == lo[1])
    return jnp.any(ground) & jnp.all(world.blueprint_done | ~ground)


def route(pos: jax.Array, goal: jax.Array, lo: jax.Array, hi: jax.Array, door: jax.Array,
          closed: jax.Array | bool = True) -> jax.Array:
    """The point to walk to now on the way from feet `pos` to `goal` (both (3,)) around the
    house with footprint `lo`..`hi` (`footprint`) and `door` cell (`door_cell`), once its walls
    are `closed` (`walls_closed`): the goal itself when both lie on the same side of the walls
    (or there is no door, or the walls are open), else through the door: to `STAND_OFF` in
    front of it on the near side, then, once in its lane (`DOOR_LANE`), to the cell beyond it
    on the far side."""
    pos = jnp.asarray(pos, jnp.float32)
    goal = jnp.asarray(goal, jnp.float32)
    dx, dz = rim_normal(door, lo, hi)
    centre = door.astype(jnp.float32) + 0.5
    ground = lo[1].astype(jnp.float32)
    outer = jnp.stack([centre[0] + const.STAND_OFF * dx, ground, centre[2] + const.STAND_OFF * dz])
    inner = jnp.stack([centre[0] - dx, ground, centre[2] - dz])
    along = (pos[0] - centre[0]) * dx + (pos[2] - centre[2]) * dz  # > 0: out of the wall
    lateral = jnp.abs((pos[0] - centre[0]) * dz - (pos[2] - centre[2]) * dx)
    in_lane = (lateral <= DOOR_LANE) & (along >= -1.0) & (along <= const.STAND_OFF + 0.5)
    in_doorway = (lateral < 0.5) & (along >= -0.5) & (along <= 0.5 + const.AGENT_HALF_WIDTH)
    agent_in, goal_in = _interior(pos, lo, hi), _interior(goal, lo, hi)
    going_in = goal_in & ~agent_in
    going_out = agent_in & ~goal_in
    leaving = ~goal_in & ~agent_in & in_doorway  # in the door on the way out: step out first
    point = jnp.where(going_in, jnp.where(in_lane, inner, outer),
                      jnp.where(going_out, jnp.where(in_lane, outer, inner),
                                jnp.where(leaving, outer, goal)))
    return jnp.where((door[0] >= 0) & jnp.asarray(closed), point, goal)


def _angles(src: jax.Array, dst: jax.Array, yaw: jax.Array, pitch: jax.Array):
    """Distance, and yaw and pitch relative to the view, from point `src` to points dst (..., 3)."""
    d = dst - src
    flat = jnp.sqrt(d[..., 0] ** 2 + d[..., 2] ** 2)
    to_yaw = jnp.rad2deg(arctan2(-d[..., 0], d[..., 2]))
    to_pitch = jnp.rad2deg(arctan2(-d[..., 1], flat + 1e-9))
    dist = jnp.sqrt(flat**2 + d[..., 1] ** 2)
    return dist, wrap_degrees(to_yaw - yaw), to_pitch - pitch


def towards(obs: dict[str, jax.Array], point: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(distance, yaw, pitch) from the agent's eye to `point`, relative to its view, read from a
    house observation (`agent_position`, `agent_yaw`, `agent_pitch`): for tree nodes that move or
    aim at a blackboard position."""
    src = obs["agent_position"] + jnp.asarray([0.0, const.AGENT_EYE, 0.0])
    return _angles(src, jnp.asarray(point, jnp.float32), obs["agent_yaw"], obs["agent_pitch"])


def _drops(world: World, origin: jax.Array):
    """Per item id: the nearest live drop's (found, distance, yaw, pitch, position)."""
    drops, agent = world.drops, world.agent
    dist, yaw, pitch = _angles(origin, drops.pos, agent.yaw, agent.pitch)  # (D,) per drop
    n = const.N_ITEMS
    found = jnp.zeros(n, bool)
    best = jnp.full(n, jnp.inf, jnp.float32)
    out_yaw, out_pitch, out_pos = jnp.zeros(n), jnp.zeros(n), jnp.zeros((n, 3))
    items = jnp.arange(n, dtype=jnp.int32)
    for d in range(drops.alive.shape[0]):  # a select chain over the small pool
        better = drops.alive[d] & (drops.item[d] == items) & (dist[d] < best)
        found = found | better
        best = jnp.where(better, dist[d], best)
        out_yaw = jnp.where(better, yaw[d], out_yaw)
        out_pitch = jnp.where(better, pitch[d], out_pitch)
        out_pos = jnp.where(better[:, None], drops.pos[d][None, :], out_pos)
    return found, best, out_yaw, out_pitch, out_pos


def house_observations(
    world: World, params: Params, find: Sequence[int] = (B.LOG,)
) -> dict[str, jax.Array]:
    """The house-building keys of one world (see `house_obs_keys`); `find` names the block kinds
    the Find scan reports (`nearest_<kind>_*`, e.g. `nearest_log_cell`), each a per-column scan
    of `const.FIND_RADIUS` cells."""
    agent, grid = world.agent, world.grid
    f32, i32 = jnp.float32, jnp.int32
    origin = eye(agent)
    has, cell, block = next_target(world, params)
    support, face, centre = support_face(grid, cell, origin)
    face_dist, face_yaw, face_pitch = _angles(origin, centre, agent.yaw, agent.pitch)
    dx = agent.pos[0] - (cell[0] + 0.5)
    dz = agent.pos[2] - (cell[2] + 0.5)
    hit = cast(grid, origin, look_vector(agent.yaw, agent.pitch), params.reach, const.RAY_STEPS)
    aimed = hit.hit & (hit.index >= 0) & (hit.face > 0)
    fills = hit.cell + take(const.FACE_NORMALS, hit.face)  # the cell a place would fill
    found, d_dist, d_yaw, d_pitch, d_pos = _drops(world, origin)
    stand = stand_point(params, grid.shape, cell)
    none3 = jnp.full((3,), -1, i32)
    out = {
        "agent_position": agent.pos.astype(f32),
        "agent_yaw": agent.yaw.astype(f32),
        "agent_pitch": agent.pitch.astype(f32),
        "target_exists": has,
        "target_cell": jnp.where(has, cell, none3).astype(i32),
        "target_block": jnp.where(has, block, 0).astype(i32),
        "target_support": jnp.where(has, support, none3).astype(i32),
        "target_face": jnp.where(has, face, 0).astype(i32),
        "face_distance": jnp.where(has, face_dist, const.NO_DISTANCE).astype(f32),
        "face_yaw": jnp.where(has, face_yaw, 0.0).astype(f32),
        "face_pitch": jnp.where(has, face_pitch, 0.0).astype(f32),
        "target_stand": jnp.where(has, stand, 0.0).astype(f32),
        "target_xz_distance": jnp.where(
            has, jnp.sqrt(dx * dx + dz * dz), const.NO_DISTANCE
        ).astype(f32),
        "aimed_cell": jnp.where(aimed, hit.cell, none3).astype(i32),
        "aimed_face": jnp.where(aimed, hit.face, 0).astype(i32),
        "target_aimed": has & aimed & jnp.all(fills == cell),
        "blocks_left": jnp.sum(~world.blueprint_done).astype(i32),
        "house_built": jnp.any(params.blueprint_cells >= 0) & jnp.all(world.blueprint_done),
        "drop_near": found & (d_dist <= const.DROP_NEAR),
        "drop_distance": jnp.where(found, d_dist, const.NO_DISTANCE).astype(f32),
        "drop_yaw": jnp.where(found, d_yaw, 0.0).astype(f32),
        "drop_pitch": jnp.where(found, d_pitch, 0.0).astype(f32),
        "drop_position": jnp.where(found[:, None], d_pos, 0.0).astype(f32),
    }
    for kind in find:
        _check_kind(kind)
        name = B(int(kind)).name.lower()
        near = nearest_block(grid, origin, int(kind))
        _, yaw, pitch = _angles(origin, near.cell.astype(f32) + 0.5, agent.yaw, agent.pitch)
        out[f"nearest_{name}_found"] = near.found
        out[f"nearest_{name}_cell"] = near.cell
        out[f"nearest_{name}_distance"] = near.distance
        out[f"nearest_{name}_in_reach"] = near.found & (near.distance <= params.reach)
        out[f"nearest_{name}_yaw"] = jnp.where(near.found, yaw, 0.0).astype(f32)
        out[f"nearest_{name}_pitch"] = jnp.where(near.found, pitch, 0.0).astype(f32)
    return out


def house_obs_keys(find: Sequence[int] = (B.LOG,)) -> tuple[str, ...]:
    """The keys `house_observations(..., find)` adds to `sims.observe`'s, in order."""
    fixed = (
        "agent_position", "agent_yaw", "agent_pitch", "target_exists", "target_cell",
        "target_block", "target_support", "target_face", "face_distance", "face_yaw",
        "face_pitch", "target_stand", "target_xz_distance", "aimed_cell", "aimed_face",
        "target_aimed", "blocks_left", "house_built", "drop_near", "drop_distance", "drop_yaw",
        "drop_pitch", "drop_position",
    )
    per_kind = tuple(
        f"nearest_{B(int(k)).name.lower()}_{field}"
        for k in find
        for field in ("found", "cell", "distance", "in_reach", "yaw", "pitch")
    )
    return fixed + per_kind


def observe(
    world: World, params: Params, find: Sequence[int] = (B.LOG,)
) -> dict[str, jax.Array]:
    """`sims.observe(world, params)` plus the house-building keys (`house_obs_keys(find)`)."""
    return {**base_observe(world, params), **house_observations(world, params, find)}

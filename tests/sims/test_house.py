"""House building (Experiment 4) on hand-made worlds: mining and pick-up, crafting, placing by the
face the eye ray aims at, the two-high door, blueprint legality, the nearest-block scan, layouts
and the house observations."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _worlds import random_command, scenario

import sims
from sims import commands, house
from sims import constants as const
from sims.physics import yaw_pitch_towards

B = const.Block
STEP = jax.jit(sims.step)
OBSERVE = jax.jit(house.observe)
GROUND = 4  # hand-made worlds: solid below y = 4


def _world(blocks=(), blueprint=(), items=(), pos=(12.5, GROUND, 11.5)):
    """A flat world (dirt below GROUND) with `blocks` = ((x, y, z, id), ...) and the agent at
    `pos` looking +z, holding `items` = ((item, count), ...)."""
    params, static = scenario("house_building", blueprint=tuple(blueprint), time_limit=10**6)
    world = sims.reset(jax.random.key(0), params, static)
    grid = np.zeros(static.grid_shape, np.int8)
    grid[:, :GROUND, :] = B.DIRT
    for x, y, z, b in blocks:
        grid[x, y, z] = b
    world = sims.with_grid(world, jnp.asarray(grid))
    inventory = np.zeros(const.N_ITEMS, np.int32)
    for item, count in items:
        inventory[item] = count
    agent = world.agent.replace(
        pos=jnp.asarray(pos, jnp.float32), yaw=jnp.float32(0.0), pitch=jnp.float32(0.0),
        inventory=jnp.asarray(inventory),
    )
    done = jnp.asarray([grid[x, y, z] == b for x, y, z, b in blueprint] or [True])
    return world.replace(agent=agent, blueprint_done=done), params


def _aim(world, point):
    """The world with the agent looking from its eye straight at `point`."""
    eye = world.agent.pos + jnp.asarray([0.0, const.AGENT_EYE, 0.0])
    yaw, pitch = yaw_pitch_towards(eye, jnp.asarray(point, jnp.float32))
    return world.replace(agent=world.agent.replace(yaw=yaw, pitch=pitch))


def _place(world, params, item=B.PLANKS):
    w = STEP(world, commands.select(item), params)
    return STEP(w, commands.place(), params)


def test_mined_log_drops_an_item_picked_up_when_the_agent_comes_close():
    w, params = _world(blocks=[(12, GROUND, 14, B.LOG)])
    w = _aim(w, (12.5, GROUND + 0.5, 14.5))
    ticks = 0
    while int(w.grid[12, GROUND, 14]) == B.LOG:
        w = STEP(w, commands.start_attack(), params)
        ticks += 1
        assert ticks <= int(const.HARDNESS_TICKS[B.LOG]) + 1
    assert ticks == int(const.HARDNESS_TICKS[B.LOG])
    w = STEP(w, commands.stop_attack(), params)
    assert int(w.agent.inventory[const.Item.LOG]) == 0  # 3 blocks away: not picked up yet
    alive = np.asarray(w.drops.alive)
    assert alive.sum() == 1 and int(w.drops.item[np.argmax(alive)]) == const.Item.LOG
    obs = OBSERVE(w, params)
    assert bool(obs["drop_near"][const.Item.LOG]) and not bool(obs["drop_near"][const.Item.DIRT])
    eye = np.asarray(w.agent.pos) + [0, const.AGENT_EYE, 0]
    want = np.linalg.norm(np.asarray(w.drops.pos[np.argmax(alive)]) - eye)
    assert abs(float(obs["drop_distance"][const.Item.LOG]) - want) < 1e-4
    assert abs(float(obs["drop_yaw"][const.Item.LOG])) < 1.0  # straight ahead
    assert float(obs["drop_distance"][const.Item.DIRT]) == const.NO_DISTANCE
    for _ in range(40):  # walk up to it
        w = STEP(w, commands.move_forward(), params)
        if int(w.agent.inventory[const.Item.LOG]) == 1:
            break
    assert int(w.agent.inventory[const.Item.LOG]) == 1 and not bool(jnp.any(w.drops.alive))
    assert not bool(OBSERVE(w, params)["drop_near"][const.Item.LOG])


def test_logs_craft_into_planks_and_six_planks_into_doors():
    w, params = _world(items=[(const.Item.LOG, 2)])
    w = STEP(w, commands.craft(const.Recipe.PLANKS), params)
    assert int(w.agent.inventory[const.Item.PLANKS]) == 4
    assert int(w.agent.inventory[const.Item.LOG]) == 1
    w = STEP(w, commands.craft(const.Recipe.DOOR), params)  # 4 planks: not enough
    assert int(w.agent.inventory[const.Item.DOOR]) == 0
    w = STEP(w, commands.craft(const.Recipe.PLANKS), params)
    w = STEP(w, commands.craft(const.Recipe.DOOR), params)
    inv = np.asarray(w.agent.inventory)
    assert inv[const.Item.DOOR] == 3 and inv[const.Item.PLANKS] == 2 and inv[const.Item.LOG] == 0


@pytest.mark.parametrize(
    "point, lands",
    [
        ((12.5, GROUND + 0.5, 14.0), (12, GROUND, 13)),  # the -z face's centre: in front of it
        ((12.5, GROUND + 0.95, 14.0), (12, GROUND, 13)),  # the -z face just under its top edge
        ((12.5, GROUND + 1.0, 14.3), (12, GROUND + 1, 14)),  # the top face just past that edge
        ((12.5, GROUND + 1.0, 14.5), (12, GROUND + 1, 14)),  # the top face's centre: on top
    ],
)
def test_a_block_is_placed_against_the_face_the_eye_ray_hits(point, lands):
    w, params = _world(blocks=[(12, GROUND, 14, B.STONE)], items=[(const.Item.PLANKS, 1)])
    w = _place(_aim(w, point), params)
    assert bool(w.events.placed)
    assert int(w.grid[lands]) == B.PLANKS and int(jnp.sum(w.grid == B.PLANKS)) == 1


def test_aiming_at_a_cells_centre_misses_where_aiming_at_its_support_face_places():
    """The roof problem in miniature: the cell on top of a block, seen from beside it."""
    target = (12, GROUND + 1, 14)
    blueprint = [(*target, int(B.PLANKS))]
    w, params = _world(blocks=[(12, GROUND, 14, B.STONE)], blueprint=blueprint,
                       items=[(const.Item.PLANKS, 1)])
    centre = _place(_aim(w, np.asarray(target) + 0.5), params)  # the manual tree's aim
    assert not bool(centre.events.placed) and int(centre.grid[target]) == B.AIR
    obs = OBSERVE(w, params)
    np.testing.assert_array_equal(np.asarray(obs["target_cell"]), target)
    np.testing.assert_array_equal(np.asarray(obs["target_support"]), (12, GROUND, 14))
    assert int(obs["target_face"]) == 4  # +y: the support's top face
    assert not bool(obs["target_aimed"])
    yaw, pitch = w.agent.yaw + obs["face_yaw"], w.agent.pitch + obs["face_pitch"]
    w = w.replace(agent=w.agent.replace(yaw=yaw, pitch=pitch))
    obs = OBSERVE(w, params)
    assert bool(obs["target_aimed"]) and abs(float(obs["face_yaw"])) < 1e-3
    w = _place(w, params)
    assert bool(w.events.placed) and int(w.grid[target]) == B.PLANKS
    assert bool(w.blueprint_done[0]) and bool(w.mission_over)
    assert bool(OBSERVE(w, params)["house_built"])


def test_the_door_fills_two_cells_and_mining_either_half_removes_both():
    w, params = _world(items=[(const.Item.DOOR, 2)])
    w = _place(_aim(w, (12.5, GROUND, 14.5)), params, B.DOOR)  # the ground's top face
    assert bool(w.events.placed) and int(w.agent.inventory[const.Item.DOOR]) == 1
    assert int(w.grid[12, GROUND, 14]) == B.DOOR and int(w.grid[12, GROUND + 1, 14]) == B.DOOR
    assert int(jnp.sum(w.grid == B.DOOR)) == 2
    w = _aim(w, (12.5, GROUND + 1.5, 14.5))  # the upper half
    for _ in range(int(const.HARDNESS_TICKS[B.DOOR]) + 1):
        w = STEP(w, commands.start_attack(), params)
    assert int(jnp.sum(w.grid == B.DOOR)) == 0
    assert int(jnp.sum(w.drops.alive & (w.drops.item == const.Item.DOOR))) == 1


def test_a_door_needs_the_cell_above_free_but_may_be_placed_over_the_agent():
    w, params = _world(blocks=[(12, GROUND + 1, 14, B.STONE)], items=[(const.Item.DOOR, 1)])
    w = _place(_aim(w, (12.5, GROUND, 14.5)), params, B.DOOR)
    assert not bool(w.events.placed) and int(w.agent.inventory[const.Item.DOOR]) == 1
    # the thesis's place: jump, look down, place under the feet (a door is passable)
    w, params = _world(items=[(const.Item.DOOR, 1)])
    w = STEP(w, commands.select(B.DOOR), params)
    for i in range(12):
        w = STEP(w, commands.make(jump=(i == 0), pitch=90.0, place=(i >= 3)), params)
        if bool(w.events.placed):
            break
    assert int(w.grid[12, GROUND, 11]) == B.DOOR and int(w.grid[12, GROUND + 1, 11]) == B.DOOR
    for _ in range(20):  # falls back through it onto the ground
        w = STEP(w, commands.noop(), params)
    assert abs(float(w.agent.pos[1]) - GROUND) < 1e-3


def test_a_blueprint_in_an_illegal_order_is_refused_naming_the_block():
    P = int(B.PLANKS)
    floating_first = ((10, 6, 10, P), (10, 4, 10, P), (10, 5, 10, P))
    with pytest.raises(sims.ScenarioError, match=r"blueprint block 0 at \(10, 6, 10\).*illegal"):
        sims.make_scenario("house_building", blueprint=floating_first)
    with pytest.raises(house.BlueprintError, match="blueprint block 1 .* repeats"):
        sims.make_scenario("house_building", blueprint=((10, 4, 10, P), (10, 4, 10, P)))
    over_door = ((10, 4, 10, int(B.DOOR)), (10, 5, 10, P))
    with pytest.raises(sims.ScenarioError, match="blueprint block 1 .* upper half"):
        sims.make_scenario("house_building", blueprint=over_door)
    sims.make_scenario("house_building", blueprint=((10, 4, 10, P), (10, 5, 10, P), (10, 6, 10, P)))


def test_the_walls_only_and_the_roofed_house_are_legal():
    for roof, n in ((True, 31 + 25), (False, 31)):
        _, static = scenario("house_building", roof=roof)
        bp = static.blueprint
        assert len(bp) == n and [b for *_, b in bp].count(B.DOOR) == 1
        house.check_blueprint(bp, static.grid_shape, min(b[1] for b in bp))
        door = next(b for b in bp if b[3] == B.DOOR)
        assert (door[0], door[1] + 1, door[2]) not in {tuple(b[:3]) for b in bp}
    # every block of the built house stands where a ray can place it: walk the order on a grid
    params, static = scenario("house_building")
    w = sims.reset(jax.random.key(0), params, static)
    grid = np.asarray(w.grid).copy()
    for i, (x, y, z, b) in enumerate(static.blueprint):
        assert grid[x, y, z] == B.AIR, i
        grid[x, y, z] = b
        if b == B.DOOR:
            grid[x, y + 1, z] = b
    built = sims.with_grid(w, jnp.asarray(grid)).replace(
        blueprint_done=jnp.ones_like(w.blueprint_done)
    )
    obs = OBSERVE(built, params)
    assert bool(obs["house_built"]) and int(obs["blocks_left"]) == 0


def test_find_radius_spans_the_house_world_from_any_cell():
    """A log in one corner of the house world is found from the opposite corner, so Find never
    misses a log the world still has."""
    params, static = scenario("house_building")
    X, Y, Z = static.grid_shape
    grid = jnp.zeros(static.grid_shape, jnp.int8).at[X - 1, Y - 1, Z - 1].set(B.LOG)
    near = house.nearest_block(grid, jnp.asarray([0.5, 0.5, 0.5]), int(B.LOG))
    assert bool(near.found)
    np.testing.assert_array_equal(np.asarray(near.cell), (X - 1, Y - 1, Z - 1))


def test_nearest_block_scan_finds_the_nearest_log_and_none_beyond_the_radius():
    logs = [(3, GROUND, 3, B.LOG), (12, GROUND + 2, 18, B.LOG), (20, GROUND, 12, B.LOG)]
    w, params = _world(blocks=logs)
    eye = w.agent.pos + jnp.asarray([0.0, const.AGENT_EYE, 0.0])
    found = jax.jit(house.nearest_block, static_argnums=(2, 3))(w.grid, eye, int(B.LOG), 16)
    assert bool(found.found)
    np.testing.assert_array_equal(np.asarray(found.cell), (12, GROUND + 2, 18))
    want = np.linalg.norm(np.asarray([12.5, GROUND + 2.5, 18.5]) - np.asarray(eye))
    assert abs(float(found.distance) - want) < 1e-5
    # brute force over every cell agrees on the distance
    cells = np.argwhere(np.asarray(w.grid) == B.LOG)
    base = np.floor(np.asarray(eye)).astype(int)
    assert ((cells - base) ** 2).sum(1).min() == ((np.asarray(found.cell) - base) ** 2).sum()
    none = house.nearest_block(w.grid, eye, int(B.LOG), 5)
    assert not bool(none.found) and float(none.distance) == const.NO_DISTANCE
    np.testing.assert_array_equal(np.asarray(none.cell), (-1, -1, -1))
    assert not bool(house.nearest_block(w.grid, eye, int(B.PLANKS)).found)
    obs = OBSERVE(w, params)
    np.testing.assert_array_equal(np.asarray(obs["nearest_log_cell"]), (12, GROUND + 2, 18))
    assert not bool(obs["nearest_log_in_reach"])
    with pytest.raises(ValueError, match="unknown block kind 42"):
        house.nearest_block(w.grid, eye, 42)
    with pytest.raises(ValueError, match="unknown block kind"):
        house.observe(w, params, find=(99,))


def test_fixed_layouts_repeat_and_random_layouts_differ_by_key():
    params, static = scenario("house_building", layout_seed=const.LAYOUT_SEED)
    a = sims.reset(jax.random.key(0), params, static)
    b = sims.reset(jax.random.key(7), params, static)
    np.testing.assert_array_equal(np.asarray(a.grid), np.asarray(b.grid))
    rp, rs = scenario("house_building")  # the default: a layout per reset key
    c = sims.reset(jax.random.key(0), rp, rs)
    d = sims.reset(jax.random.key(7), rp, rs)
    assert bool(jnp.any(c.grid != d.grid))
    np.testing.assert_array_equal(
        np.asarray(sims.reset(jax.random.key(0), rp, rs).grid), np.asarray(c.grid)
    )
    for g in (a.grid, c.grid, d.grid):
        assert int(jnp.sum(g == B.LOG)) == 4 * static.n_trees and int(jnp.sum(g == B.LEAVES)) > 0
        heights = np.asarray(jnp.sum(sims.constants.SOLID[g.astype(jnp.int32)], axis=1))
        assert heights.max() > heights.min()  # elevation


def test_house_observations_have_their_keys_and_stay_finite_under_random_play():
    params, static = scenario("house_building")
    keys = jax.random.split(jax.random.key(3), 4)
    worlds = jax.vmap(lambda k: sims.reset(k, params, static))(keys)
    inv = worlds.agent.inventory.at[:, const.Item.PLANKS].set(20).at[:, const.Item.DOOR].set(2)
    worlds = worlds.replace(agent=worlds.agent.replace(inventory=inv))
    step = jax.jit(jax.vmap(sims.step, in_axes=(0, 0, None)))
    observe = jax.jit(jax.vmap(house.observe, in_axes=(0, None)))
    key = jax.random.key(4)
    for t in range(60):
        key, k = jax.random.split(key)
        worlds = step(worlds, jax.vmap(random_command)(jax.random.split(k, 4)), params)
        if t % 15 == 14:
            obs = observe(worlds, params)
            assert set(obs) == set(sims.OBS_KEYS) | set(house.house_obs_keys())
            for name, v in obs.items():
                if jnp.issubdtype(v.dtype, jnp.floating):
                    assert bool(jnp.all(jnp.isfinite(v))), name
            assert bool(jnp.all(obs["face_distance"] <= const.NO_DISTANCE))
            assert bool(jnp.all(jnp.abs(obs["face_yaw"]) <= 180.0))
            assert bool(jnp.all((obs["blocks_left"] >= 0) & (obs["blocks_left"] <= 56)))
    d = jax.tree.map(lambda a: a[0], obs)
    dist, yaw, _ = house.towards(d, d["target_cell"].astype(jnp.float32) + 0.5)
    assert abs(float(dist) - float(d["target_distance"])) < 1e-3
    assert abs(float(yaw) - float(d["target_yaw"])) < 1e-2


def _reference_build(grid, blueprint, count, agent_pos):
    """`house.built_up_to` in numpy: the first `count` blocks written one at a time."""
    grid = np.array(grid)
    lo = np.asarray(agent_pos) - [const.AGENT_HALF_WIDTH, 0.0, const.AGENT_HALF_WIDTH]
    hi = np.asarray(agent_pos) + [const.AGENT_HALF_WIDTH, const.AGENT_HEIGHT,
                                   const.AGENT_HALF_WIDTH]
    placed = []
    for i, (x, y, z, b) in enumerate(blueprint[:count]):
        cell = np.asarray([x, y, z], np.float32)
        inside = np.all((lo < cell + 1 - 1e-4) & (cell < hi - 1e-4))
        if grid[x, y, z] == b or (inside and b != B.DOOR):
            continue
        grid[x, y, z] = b
        if b == B.DOOR:
            grid[x, y + 1, z] = B.DOOR
        placed.append(i)
    return grid, placed


@pytest.mark.parametrize("count", [0, 7, 30, 56])
def test_built_up_to_places_the_first_blocks_as_the_numpy_reference_does(count):
    params, static = scenario("house_building")
    world = sims.reset(jax.random.key(5), params, static)
    blueprint = static.blueprint
    # stand the agent in blueprint block 3's cell: that block is skipped, the rest placed
    x, y, z, _ = blueprint[3]
    world = world.replace(agent=world.agent.replace(
        pos=jnp.asarray([x + 0.5, y, z + 0.5], jnp.float32)))
    built = jax.jit(house.built_up_to)(world, params, jnp.int32(count))
    want, placed = _reference_build(world.grid, blueprint, count, world.agent.pos)
    np.testing.assert_array_equal(np.asarray(built.grid), want)
    np.testing.assert_array_equal(np.asarray(built.columns), np.asarray(
        sims.grid.solid_columns(built.grid)))
    done = np.asarray(built.blueprint_done)
    assert set(np.flatnonzero(done & ~np.asarray(world.blueprint_done))) == set(placed)
    if count > 3:
        assert not done[3]  # under the agent
    obs = OBSERVE(built, params)
    assert int(obs["blocks_left"]) == len(blueprint) - int(done.sum())
    assert bool(obs["house_built"]) == bool(done.all())
    if count == 56:  # all but the cells the agent's body fills (block 3 and the one above)
        assert 1 <= int(obs["blocks_left"]) <= 2
        assert np.asarray(obs["target_cell"]).tolist() == [x, y, z]


def test_stand_point_is_outside_the_rim_and_under_the_roofs_middle():
    params, static = scenario("house_building")
    stand = jax.jit(lambda c: house.stand_point(params, static.grid_shape, c))
    cells = np.asarray([b[:3] for b in static.blueprint])
    lo, hi = cells.min(0), cells.max(0)
    ground = lo[1]
    off = const.STAND_OFF
    for x, y, z in [(lo[0], ground, lo[2] + 2), (hi[0], ground + 1, lo[2] + 1),
                    (lo[0] + 2, ground, lo[2]), (lo[0] + 1, ground, hi[2]),
                    (lo[0] + 2, hi[1], lo[2] + 2)]:
        got = np.asarray(stand(jnp.asarray([x, y, z])))
        want = np.asarray([x + 0.5, ground, z + 0.5], np.float32)
        if x == lo[0]:
            want[0] -= off
        elif x == hi[0]:
            want[0] += off
        elif z == lo[2]:
            want[2] -= off
        elif z == hi[2]:
            want[2] += off
        np.testing.assert_allclose(got, want, atol=1e-6, err_msg=str((x, y, z)))
    # the rim's stand points lie outside the footprint, the middle's inside it
    assert float(stand(jnp.asarray([lo[0], ground, lo[2] + 2]))[0]) < lo[0]
    inner = np.asarray(stand(jnp.asarray([lo[0] + 2, hi[1], lo[2] + 2])))
    assert lo[0] < inner[0] < hi[0] + 1 and lo[2] < inner[2] < hi[2] + 1


def test_route_goes_through_the_door_only_when_the_walls_stand_between():
    params, static = scenario("house_building")
    lo, hi = house.footprint(params, static.grid_shape)
    door = house.door_cell(params, static.grid_shape)
    cells = np.asarray([b[:3] for b in static.blueprint])
    np.testing.assert_array_equal(np.asarray(lo), cells.min(0))
    np.testing.assert_array_equal(np.asarray(hi), cells.max(0))
    (d,) = [b[:3] for b in static.blueprint if b[3] == B.DOOR]
    np.testing.assert_array_equal(np.asarray(door), d)
    assert d[2] == lo[2]  # the door is in the -z wall: its outside is -z
    route = jax.jit(house.route)
    cx, cz, g = d[0] + 0.5, d[2] + 0.5, float(lo[1])
    outer, inner = [cx, g, cz - const.STAND_OFF], [cx, g, cz + 1.0]
    inside = [lo[0] + 1.5, g, lo[2] + 1.5]  # under the roof's first inner cell
    outside = [lo[0] - 1.5, g, lo[2] + 0.5]  # a wall's stand point
    far = [lo[0] - 6.0, g, lo[2] - 6.0]

    def at(pos, goal):
        return np.asarray(route(jnp.asarray(pos, jnp.float32), jnp.asarray(goal, jnp.float32),
                                lo, hi, door)).tolist()

    assert at(far, outside) == outside and at(inside, [lo[0] + 3.5, g, lo[2] + 3.5]) == [
        lo[0] + 3.5, g, lo[2] + 3.5]  # same side: straight there
    assert at(far, inside) == outer  # in: to the front of the door first,
    assert at([cx + 0.1, g, cz - 1.5], inside) == inner  # then, in its lane, through it
    assert at([cx + 0.4, g, cz - 1.5], inside) == outer  # (off the lane: line up first)
    assert at(inside, outside) == inner  # out: to the door's inside,
    assert at(inner, outside) == outer  # through it,
    assert at([cx, g, cz], outside) == outer  # out of the doorway,
    assert at([cx, g, cz - 1.0], outside) == outside  # then straight to the goal
    open_walls = route(jnp.asarray(far, jnp.float32), jnp.asarray(inside, jnp.float32), lo, hi,
                       door, False)  # walls not closed yet: a gap may be shorter
    np.testing.assert_allclose(open_walls, inside)
    nodoor = jnp.full((3,), -1, jnp.int32)
    np.testing.assert_allclose(route(jnp.asarray(far), jnp.asarray(inside), lo, hi, nodoor),
                               inside)


def test_walking_the_route_enters_the_walled_house_where_walking_straight_stops():
    """On the built walls: a walker heading for `route`'s point reaches a stand inside; one
    heading straight for it stays outside against the wall."""
    params, static = scenario("house_building", time_limit=10**6)
    world = sims.reset(jax.random.key(0), params, static)
    walls = len([b for b in static.blueprint if b[1] < static.blueprint[-1][1]])
    world = jax.jit(house.built_up_to)(world, params, jnp.int32(walls))
    assert bool(house.walls_closed(world, params, static.grid_shape))
    assert not bool(house.walls_closed(jax.jit(house.built_up_to)(
        sims.reset(jax.random.key(0), params, static), params, jnp.int32(walls // 2)),
        params, static.grid_shape))  # the ground layer less its last block
    lo, hi = house.footprint(params, static.grid_shape)
    door = house.door_cell(params, static.grid_shape)
    goal = jnp.asarray([lo[0] + 1.5, lo[1], lo[2] + 1.5], jnp.float32)

    @jax.jit
    def walk(world, routed):
        def body(world, k):
            pos = world.agent.pos
            point = jnp.where(routed, house.route(pos, goal, lo, hi, door), goal)
            yaw, _ = yaw_pitch_towards(pos, point)
            del k
            turn = jnp.clip(sims.physics.wrap_degrees(yaw - world.agent.yaw), -30.0, 30.0)
            go = jnp.hypot(point[0] - pos[0], point[2] - pos[2]) > 0.3  # stop there
            return sims.step(world, commands.make(forward=go.astype(jnp.int32), turn=turn),
                             params), None
        return jax.lax.scan(body, world, jax.random.split(jax.random.key(1), 600))[0]

    def reached(routed):
        p = np.asarray(walk(world, routed).agent.pos)
        return float(np.hypot(p[0] - goal[0], p[2] - goal[2])) < 0.5
    assert reached(True) and not reached(False)

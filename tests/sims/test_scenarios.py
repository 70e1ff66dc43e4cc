"""Scenario building, validation errors, world generation and the pooled auto-reset."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _worlds import scenario

import sims
from sims import constants as const
from sims.worldgen import house_blueprint, ring_walk


@pytest.mark.parametrize("name", sorted(sims.SCENARIOS))
def test_same_key_same_world_and_other_key_other_world(name):
    params, static = scenario(name)
    a = sims.reset(jax.random.key(5), params, static)
    b = sims.reset(jax.random.key(5), params, static)
    c = sims.reset(jax.random.key(6), params, static)
    a, b, c = (w.replace(key=jax.random.key_data(w.key)) for w in (a, b, c))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    differs = (not np.array_equal(np.asarray(a.grid), np.asarray(c.grid))) or not np.array_equal(
        np.asarray(a.agent.pos), np.asarray(c.agent.pos)
    )
    assert differs


def test_skeleton_arena_starts_ten_blocks_apart_on_flat_grass():
    params, static = scenario("skeleton_arena", spawn_jitter=0.0)
    w = sims.reset(jax.random.key(0), params, static)
    d = np.linalg.norm(np.asarray(w.mobs.pos[0] - w.agent.pos))
    assert abs(d - 10.0) < 1.0  # both snapped to cell centres
    grid = np.asarray(w.grid)
    assert (grid[:, 0, :] == const.Block.GRASS).all() and (grid[:, 1:, :] == 0).all()
    assert int(w.mobs.kind[0]) == const.MobType.SKELETON


def test_obstacle_arena_has_walls_a_pen_and_obstacles():
    params, static = scenario("obstacle_arena")
    w = sims.reset(jax.random.key(1), params, static)
    grid = np.asarray(w.grid)
    assert (grid[0, 1:4, :] == const.Block.WALL).all() and (
        grid[:, 1:4, -1] == const.Block.WALL
    ).all()
    ax, _, az = np.floor(np.asarray(w.agent.pos)).astype(int)
    ring = [
        grid[x, 1, z]
        for x in range(ax - 2, ax + 3)
        for z in range(az - 2, az + 3)
        if max(abs(x - ax), abs(z - az)) == 2
    ]
    assert all(b == const.Block.WALL for b in ring)
    assert (grid[ax - 1 : ax + 2, 1:3, az - 1 : az + 2] == 0).all()
    interior = grid[2:-2, 1, 2:-2] == const.Block.WALL
    assert interior.sum() >= static.n_obstacles  # pillars (plus the pen's rim)


def test_mob_rotation_pool_cycles_types_and_reset_done_replaces_only_finished():
    params, static = scenario("mob_rotation")
    pool = sims.make_pool(jax.random.key(0), params, static, 6, chunk=3)
    assert [int(k) for k in pool.mobs.kind[:, 0]] == [0, 1, 2, 0, 1, 2]
    worlds = jax.tree.map(lambda a: a[:4], pool)
    worlds = worlds.replace(
        mission_over=jnp.asarray([True, False, True, False]),
        tick=jnp.asarray([50, 60, 70, 80], jnp.int32),
    )
    new = sims.reset_done(worlds, pool, jax.random.key(1), static.n_mob_types)
    assert [int(t) for t in new.tick] == [0, 60, 0, 80]
    assert [bool(m) for m in new.mission_over] == [False, False, False, False]
    for i in (0, 2):  # the next type in rotation after the finished world's
        assert int(new.mobs.kind[i, 0]) == (int(worlds.mission[i]) + 1) % 3
        assert int(new.mission[i]) == int(worlds.mission[i]) + 1
    np.testing.assert_array_equal(np.asarray(new.grid[1]), np.asarray(worlds.grid[1]))


def test_house_blueprint_order_is_legal_and_terrain_has_trees():
    params, static = scenario("house_building")
    w = sims.reset(jax.random.key(2), params, static)
    grid = np.asarray(w.grid)
    assert (grid == const.Block.LOG).sum() == 4 * static.n_trees
    placed = set()
    for x, y, z, b in static.blueprint:
        assert grid[x, y, z] == 0  # the site is clear
        support = [
            (x + dx, y + dy, z + dz)
            for dx, dy, dz in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))
        ]
        assert any(c in placed or grid[c] != 0 for c in support), (x, y, z)
        placed.add((x, y, z))
    kinds = [b for *_, b in static.blueprint]
    # two rings of 16 less the door's upper half (the door is two cells high), then the roof
    assert kinds.count(const.Block.DOOR) == 1 and len(kinds) == 16 * 2 - 1 + 25
    walls_only, s2 = scenario("house_building", roof=False)
    assert len(s2.blueprint) == 31


@pytest.mark.parametrize("size", [1, 2, 3, 5, 6])
def test_ring_walk_goes_around_the_rim_one_neighbour_at_a_time(size):
    walk = ring_walk(3, 7, size)
    rim = {(x, z) for x in range(3, 3 + size) for z in range(7, 7 + size)
           if x in (3, 2 + size) or z in (7, 6 + size)}
    assert len(walk) == len(rim) and set(walk) == rim  # every rim cell once
    for (x, z), (u, w) in zip(walk, walk[1:] + walk[:1], strict=True):
        assert abs(x - u) + abs(z - w) == (0 if size == 1 else 1)  # a closed walk


def test_ring_walk_starts_where_asked_and_refuses_a_cell_off_the_rim():
    walk = ring_walk(3, 7, 4)
    assert ring_walk(3, 7, 4, start=walk[5]) == walk[5:] + walk[:5]
    assert ring_walk(3, 7, 4, start=(3, 7)) == walk
    with pytest.raises(ValueError, match=r"start \(4, 8\) is not on the rim"):
        ring_walk(3, 7, 4, start=(4, 8))


def test_roof_rim_ends_above_the_door_and_the_inner_roof_starts_behind_it():
    """The builder ends the rim in front of the door and walks straight in for the first inner
    block (placed from inside, under it)."""
    blueprint = house_blueprint(10, 4, 10)
    (door,) = [c for c in blueprint if c[3] == const.Block.DOOR]
    roof = [c for c in blueprint if c[1] == 6]
    rim, inner = roof[:16], roof[16:]
    assert rim[-1][:3] == (door[0], 6, door[2])
    assert inner[0][:3] == (door[0], 6, door[2] + 1)
    assert inner[-1][:3] == (12, 6, 12)  # the centre last, once it has neighbours


def test_each_wall_layer_and_roof_ring_is_built_around_the_house():
    """Consecutive blocks of a layer (the door's upper half skipped) and of a roof ring are
    neighbours, so the builder never crosses the house for the next one."""
    blueprint = house_blueprint(10, 4, 10)
    for a, b in zip(blueprint, blueprint[1:], strict=False):
        step = sum(abs(p - q) for p, q in zip(a[:3], b[:3], strict=True))
        same_layer = a[1] == b[1]
        ring_change = a[1] == 6 and max(abs(a[0] - 12), abs(a[2] - 12)) != max(
            abs(b[0] - 12), abs(b[2] - 12))
        if same_layer and not ring_change:
            assert step <= 2, (a, b)  # beside it (2: around the skipped upper half of the door)


def test_invalid_scenarios_are_refused_with_the_culprit_named():
    with pytest.raises(sims.ScenarioError, match="arena_size"):
        sims.make_scenario("skeleton_arena", arena_size=40)
    with pytest.raises(sims.ScenarioError, match="n_arrows"):
        sims.make_scenario("skeleton_arena", n_arrows=0)
    with pytest.raises(sims.ScenarioError, match="blueprint block 0"):
        sims.make_scenario("house_building", blueprint=((30, 4, 4, int(const.Block.PLANKS)),))
    with pytest.raises(sims.ScenarioError, match="unknown parameter 'speed'"):
        sims.make_scenario("skeleton_arena", speed=3)
    with pytest.raises(sims.ScenarioError, match="unknown scenario"):
        sims.make_scenario("nether")
    with pytest.raises(ValueError, match="pool size"):
        params, static = scenario("skeleton_arena")
        sims.make_pool(jax.random.key(0), params, static, 0)
    assert house_blueprint(0, 1, 0, roof=False)[0] == (0, 1, 0, int(const.Block.PLANKS))

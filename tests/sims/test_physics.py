"""Movement: collision against a brute-force overlap check, walking speeds, jumping, pens; the
angle helpers against numpy."""

import jax
import jax.numpy as jnp
import numpy as np
from _worlds import batched_reset, overlaps_solid, random_rollout, scenario

import sims
from sims import commands, physics
from sims import constants as const
from sims.grid import solid_columns
from sims.physics import move_box

B, T = 8, 120


def test_agent_and_mobs_never_enter_solid_blocks_under_random_play():
    params, static = scenario("obstacle_arena", time_limit=10**6)
    worlds = batched_reset(static)(jax.random.split(jax.random.key(0), B), params)
    _, traj = random_rollout(static, T)(worlds, jax.random.key(1), params)
    grid = np.asarray(traj.grid)
    pos = np.asarray(traj.agent.pos)
    mob_pos, alive = np.asarray(traj.mobs.pos), np.asarray(traj.mobs.alive)
    moved = 0.0
    for t in range(0, T, 3):
        for b in range(B):
            assert not overlaps_solid(
                grid[t, b], pos[t, b], const.AGENT_HALF_WIDTH, const.AGENT_HEIGHT
            ), (t, b, pos[t, b])
            if alive[t, b, 0]:
                assert not overlaps_solid(
                    grid[t, b], mob_pos[t, b, 0], const.MOB_HALF_WIDTH, const.MOB_HEIGHT[0]
                ), (t, b)
    moved = np.abs(pos[-1] - pos[0]).sum()
    assert moved > 1.0  # the agents did move
    health = np.asarray(traj.agent.health)
    assert (health >= 0).all() and (health <= 20).all()
    assert (np.asarray(traj.agent.inventory) >= 0).all()


MOVE = jax.jit(move_box, static_argnums=3)


def _reference_move(grid, pos, delta, hw, h):
    """Axis by axis (y, x, z): take the move unless the moved box overlaps a solid block."""
    pos = np.array(pos, dtype=np.float64)
    for axis in (1, 0, 2):
        trial = pos.copy()
        trial[axis] += delta[axis]
        loose, strict = (overlaps_solid(grid, trial, hw, h, tol=t) for t in (5e-3, -5e-3))
        if loose != strict:
            return pos, "ambiguous"  # the move ends within a hair of a block face
        if not loose:
            pos = trial
        else:
            return pos, axis
    return pos, None


def test_move_box_agrees_with_reference_on_free_moves():
    rng = np.random.default_rng(3)
    grid = np.where(rng.random((8, 6, 8)) < 0.2, const.Block.STONE, 0).astype(np.int8)
    grid[:, 0, :] = const.Block.STONE
    checked = 0
    for _ in range(300):
        pos = rng.uniform([1, 1, 1], [7, 3, 7])
        if overlaps_solid(grid, pos, 0.3, 1.8):
            continue
        delta = rng.uniform(-0.4, 0.4, 3)
        got, hit = MOVE(
            solid_columns(jnp.asarray(grid)),
            jnp.asarray(pos, jnp.float32),
            jnp.asarray(delta, jnp.float32),
            0.3,
            jnp.float32(1.8),
        )
        got = np.asarray(got)
        assert not overlaps_solid(grid, got, 0.3, 1.8)
        ref, blocked_axis = _reference_move(grid, pos, delta, 0.3, 1.8)
        if blocked_axis == "ambiguous":
            continue
        if blocked_axis is None:
            np.testing.assert_allclose(got, pos + delta, atol=1e-4)
            assert not np.asarray(hit).any()
            checked += 1
        else:
            assert bool(hit[blocked_axis])
    assert checked > 30


def _flat():
    params, static = scenario("skeleton_arena", time_limit=10**6, ends_on_enemy_death=False)
    world = sims.reset(jax.random.key(0), params, static)
    # no enemy: the agent walks alone
    return world.replace(mobs=world.mobs.replace(alive=jnp.zeros_like(world.mobs.alive))), params


STEP = jax.jit(sims.step)


def _run(world, params, cmd, n):
    ys = []
    for _ in range(n):
        world = STEP(world, cmd, params)
        ys.append(np.asarray(world.agent.pos))
    return world, np.asarray(ys)


def test_walk_and_sneak_speeds_match_minecraft():
    world, params = _flat()
    world = world.replace(agent=world.agent.replace(yaw=jnp.float32(90.0)))  # facing -x
    start = np.asarray(world.agent.pos)
    walked, _ = _run(world, params, commands.move_forward(), 10)
    np.testing.assert_allclose(start[0] - float(walked.agent.pos[0]), 10 * 4.317 / 20, rtol=1e-4)
    slow = commands.make(forward=1, slow=True)
    crept, _ = _run(world, params, slow, 10)
    np.testing.assert_allclose(start[0] - float(crept.agent.pos[0]), 10 * 1.31 / 20, rtol=1e-4)
    diag, _ = _run(world, params, commands.move("NE"), 10)
    np.testing.assert_allclose(
        np.linalg.norm(np.asarray(diag.agent.pos - start)[[0, 2]]), 10 * 4.317 / 20, rtol=1e-4
    )


def test_jump_reaches_about_one_and_a_quarter_blocks_and_lands():
    world, params = _flat()
    world = STEP(world, commands.noop(), params)
    y0 = float(world.agent.pos[1])
    world, ys = _run(world, params, commands.jump(), 1)
    world, more = _run(world, params, commands.noop(), 15)
    peak = max(ys[:, 1].max(), more[:, 1].max()) - y0
    assert 1.2 < peak < 1.3
    assert abs(float(world.agent.pos[1]) - y0) < 1e-5 and bool(world.agent.on_ground)


def test_pen_rim_needs_a_jump():
    params, static = scenario("obstacle_arena", time_limit=10**6, ends_on_enemy_death=False)
    world = sims.reset(jax.random.key(2), params, static)
    world = world.replace(
        mobs=world.mobs.replace(alive=jnp.zeros_like(world.mobs.alive)),
        agent=world.agent.replace(yaw=jnp.float32(0.0)),
    )
    start = np.asarray(world.agent.pos)
    walked, _ = _run(world, params, commands.move_forward(), 30)
    assert float(walked.agent.pos[2]) - start[2] < 1.5  # stopped by the rim
    cmd = commands.make(forward=1, jump=True)
    jumped, _ = _run(world, params, cmd, 30)
    assert float(jumped.agent.pos[2]) - start[2] > 2.5  # over the rim


def test_arctan2_matches_numpy_to_a_few_ulp_with_its_signs():
    rng = np.random.default_rng(0)
    y = np.concatenate([rng.normal(size=20000), rng.uniform(-1e3, 1e3, 20000)]).astype(np.float32)
    x = np.concatenate([rng.normal(size=20000), rng.uniform(-1e3, 1e3, 20000)]).astype(np.float32)
    x[:500], y[500:1000], y[1000:1500] = 0.0, 0.0, x[1000:1500]  # on the axes and diagonals
    special = np.asarray([[0, 0], [-0.0, 0], [0, -1], [-0.0, -1], [1, 0], [-1, 0], [1e-30, -1e-30]],
                         np.float32)
    y, x = np.concatenate([y, special[:, 0]]), np.concatenate([x, special[:, 1]])
    got = np.asarray(jax.jit(physics.arctan2)(y, x)).astype(np.float64)
    want = np.arctan2(y.astype(np.float64), x.astype(np.float64))
    ulp = np.spacing(np.abs(want).astype(np.float32)).astype(np.float64)
    assert np.max(np.abs(got - want) / np.maximum(ulp, 1e-45)) <= 4
    np.testing.assert_array_equal(np.signbit(got), np.signbit(np.arctan2(y, x)))


def test_wrap_degrees_matches_the_modulo_definition():
    a = np.linspace(-900, 900, 20001).astype(np.float32)
    got = np.asarray(physics.wrap_degrees(jnp.asarray(a)))
    want = (a.astype(np.float64) + 180.0) % 360.0 - 180.0
    assert got.min() >= -180.0 and got.max() <= 180.0
    near_edge = np.abs(np.abs(want) - 180.0) < 1e-3  # where -180 and 180 are the same angle
    np.testing.assert_allclose(got[~near_edge], want[~near_edge], atol=1e-4)

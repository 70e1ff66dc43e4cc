"""The world's solid-column masks stay equal to the grid they cache; the fused per-tick noise
equals JAX's own `uniform(fold_in(key, tick))` bit for bit."""

import jax
import jax.numpy as jnp
import numpy as np
from _worlds import batched_reset, random_rollout, scenario

import sims
from sims import constants as const
from sims.grid import solid_at, solid_columns, solid_in_columns, write_block
from sims.noise import tick_uniform


def _reference_columns(grid: np.ndarray) -> np.ndarray:
    """Column masks by loops over numpy cells."""
    X, Y, Z = grid.shape
    solid = np.asarray(const.SOLID)
    out = np.zeros((X, Z), np.int64)
    for x in range(X):
        for z in range(Z):
            out[x, z] = sum(1 << y for y in range(Y) if solid[grid[x, y, z]])
    return out


def test_solid_columns_match_a_loop_over_cells():
    rng = np.random.default_rng(0)
    grid = rng.integers(0, const.N_BLOCKS, (5, 12, 4)).astype(np.int8)
    got = np.asarray(solid_columns(jnp.asarray(grid)))
    assert got.dtype == np.uint16
    np.testing.assert_array_equal(got.astype(np.int64), _reference_columns(grid))


def test_write_block_updates_one_bit_and_skips_when_not_asked():
    rng = np.random.default_rng(1)
    grid = jnp.asarray(rng.integers(0, const.N_BLOCKS, (6, 8, 7)).astype(np.int8))
    cols = solid_columns(grid)
    write = jax.jit(write_block)
    for i in range(60):
        index = jnp.int32(rng.integers(0, grid.size))
        value = jnp.int32(rng.choice([const.Block.AIR, const.Block.DOOR, const.Block.PLANKS]))
        do = jnp.bool_(i % 3 != 0)
        new_grid, new_cols = write(grid, cols, index, value, do)
        want = grid.reshape(-1).at[index].set(value.astype(jnp.int8)).reshape(grid.shape)
        np.testing.assert_array_equal(new_grid, want if bool(do) else grid)
        np.testing.assert_array_equal(new_cols, solid_columns(new_grid))
        grid, cols = new_grid, new_cols


def test_columns_follow_the_grid_through_random_house_play():
    params, static = scenario("house_building")
    worlds = batched_reset(static)(jax.random.split(jax.random.key(2), 6), params)
    inv = worlds.agent.inventory.at[:, const.Item.PLANKS].set(30).at[:, const.Item.DIRT].set(30)
    worlds = worlds.replace(agent=worlds.agent.replace(inventory=inv))
    _, traj = random_rollout(static, 60)(worlds, jax.random.key(4), params)
    assert int(np.sum(np.asarray(traj.events.placed))) > 0  # the grid did change
    want = jax.jit(jax.vmap(jax.vmap(solid_columns)))(traj.grid)
    np.testing.assert_array_equal(np.asarray(traj.columns), np.asarray(want))


def test_with_grid_rebuilds_the_masks():
    params, static = scenario("skeleton_arena")
    world = sims.reset(jax.random.key(0), params, static)
    grid = np.asarray(world.grid).copy()
    grid[3, 1:4, 5] = const.Block.WALL
    walled = sims.with_grid(world, grid)
    assert int(walled.columns[3, 5]) == 0b1111  # grass floor + three wall blocks
    np.testing.assert_array_equal(walled.columns, solid_columns(walled.grid))


def test_tick_uniform_is_jax_uniform_of_fold_in_bit_for_bit():
    keys = jax.random.split(jax.random.key(7), 300)
    ticks = jnp.arange(300, dtype=jnp.int32) * 977 + 3
    ours = jax.jit(jax.vmap(lambda k, t: tick_uniform(k, t, 4)))(keys, ticks)
    ref = jax.jit(jax.vmap(lambda k, t: jax.random.uniform(jax.random.fold_in(k, t), (4,))))(
        keys, ticks
    )
    np.testing.assert_array_equal(np.asarray(ours).view(np.uint32), np.asarray(ref).view(np.uint32))


def test_solid_in_columns_matches_solid_at_inside_and_outside_the_grid():
    rng = np.random.default_rng(5)
    grid = jnp.asarray(rng.integers(0, const.N_BLOCKS, (6, 10, 5)).astype(np.int8))
    cells = jnp.asarray(rng.integers(-2, 12, (400, 3)).astype(np.int32))
    got = solid_in_columns(solid_columns(grid), 10, cells[:, 0], cells[:, 1], cells[:, 2])
    np.testing.assert_array_equal(got, solid_at(grid, cells))

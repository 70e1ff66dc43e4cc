"""The per-step column masks against the grid they summarise, and collision through them against
collision through the grid slice (the two read paths of `physics.move_box`)."""

import jax
import jax.numpy as jnp
import numpy as np

from sims import constants as const
from sims.grid import solid_at
from sims.physics import column_masks, move_box

SHAPE = (10, 6, 9)
N = 256


def _grid(seed):
    rng = np.random.default_rng(seed)
    return np.where(rng.random(SHAPE) < 0.25, rng.integers(1, const.N_BLOCKS, SHAPE), 0).astype(
        np.int8
    )


def test_column_bits_are_the_solid_cells():
    grid = _grid(0)
    masks = np.asarray(column_masks(jnp.asarray(grid)))
    cells = np.stack(np.meshgrid(*[np.arange(s) for s in SHAPE], indexing="ij"), -1)
    solid = np.asarray(solid_at(jnp.asarray(grid), jnp.asarray(cells)))
    for y in range(SHAPE[1]):
        np.testing.assert_array_equal((masks >> y) & 1, solid[:, y, :].astype(np.uint32))


MOVE = jax.jit(
    jax.vmap(
        lambda g, c, p, d, h, use: jax.lax.cond(
            use,
            lambda: move_box(g, p, d, const.AGENT_HALF_WIDTH, h, c),
            lambda: move_box(g, p, d, const.AGENT_HALF_WIDTH, h),
        ),
        in_axes=(None, None, 0, 0, 0, None),
    )
)


def test_move_box_same_through_columns_and_grid():
    for seed in range(3):
        rng = np.random.default_rng(10 + seed)
        grid = jnp.asarray(_grid(seed))
        cols = column_masks(grid)
        pos = rng.uniform([-0.5, 0.0, -0.5], np.asarray(SHAPE) + 0.5, (N, 3)).astype(np.float32)
        pos[::3] = np.floor(pos[::3]) + 0.3  # boxes touching cell faces
        delta = rng.uniform(-0.6, 0.6, (N, 3)).astype(np.float32)
        delta[::4, 1] = 0.0
        height = rng.choice(np.asarray(const.MOB_HEIGHT + (const.AGENT_HEIGHT,)), N)
        args = (grid, cols, pos, delta, height.astype(np.float32))
        via_cols, via_grid = MOVE(*args, True), MOVE(*args, False)
        for a, b in zip(via_cols, via_grid):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))

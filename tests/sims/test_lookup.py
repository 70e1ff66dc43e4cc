"""sims.lookup.take equals numpy indexing for the table shapes and dtypes the simulator uses."""

import jax
import jax.numpy as jnp
import numpy as np

from sims import constants as const
from sims.lookup import take


def test_take_matches_numpy_indexing():
    rng = np.random.default_rng(0)
    for table in (const.SOLID, const.HARDNESS_TICKS, const.DROP_ITEM, const.FACE_NORMALS,
                  jnp.asarray(const.MOB_HEIGHT)):
        n = table.shape[0]
        index = jnp.asarray(rng.integers(0, n, size=(5, 4)), jnp.int32)
        got = jax.jit(take)(table, index)
        want = np.asarray(table)[np.asarray(index)]
        assert got.dtype == table.dtype and got.shape == want.shape
        np.testing.assert_array_equal(np.asarray(got), want)

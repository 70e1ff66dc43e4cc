"""Replacing finished worlds from the pool: the scatter path equals a whole-batch select."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims.pool import replace_finished, sparse_reset_limit

BATCH, POOL = 64, 10


def _trees(key):
    k1, k2, k3, k4 = jax.random.split(key, 4)
    current = {"grid": jax.random.randint(k1, (BATCH, 4, 3), 0, 9),
               "pos": jax.random.normal(k2, (BATCH, 3))}
    pool = {"grid": jax.random.randint(k3, (POOL, 4, 3), 10, 19),
            "pos": jax.random.normal(k4, (POOL, 3)) + 100.0}
    return current, pool


@pytest.mark.parametrize("n_done", [0, 1, 5, sparse_reset_limit(BATCH),
                                    sparse_reset_limit(BATCH) + 1, BATCH])
def test_replace_finished_equals_select(n_done):
    current, pool = _trees(jax.random.key(n_done))
    rng = np.random.default_rng(n_done)
    done = np.zeros(BATCH, bool)
    done[rng.choice(BATCH, n_done, replace=False)] = True
    pick = rng.integers(0, POOL, BATCH)
    got = jax.jit(replace_finished)(jnp.asarray(done), jnp.asarray(pick), pool, current)
    for name in current:
        want = np.where(done.reshape((BATCH,) + (1,) * (current[name].ndim - 1)),
                        np.asarray(pool[name])[pick], np.asarray(current[name]))
        np.testing.assert_array_equal(np.asarray(got[name]), want)


def test_sparse_reset_limit_bounds():
    assert sparse_reset_limit(4) == 4
    assert sparse_reset_limit(64) == 8
    assert sparse_reset_limit(4096) == 256

"""`fence` changes nothing (bit for bit) and `length` is the Euclidean norm."""

import jax
import jax.numpy as jnp
import numpy as np

from sims.fusion import fence
from sims.physics import length


def test_fence_returns_its_input_bit_for_bit():
    floats = jnp.asarray([0.0, -0.0, 1.5, -3.25e-38, jnp.inf, -jnp.inf, jnp.nan, 1e30], jnp.float32)
    got = jax.jit(fence)(floats)
    assert got.dtype == floats.dtype
    np.testing.assert_array_equal(
        np.asarray(got).view(np.uint32), np.asarray(floats).view(np.uint32)
    )
    for v in (
        jnp.asarray([[-5, 0, 7], [2**31 - 1, -(2**31), 3]], jnp.int32),
        jnp.asarray([0, 1, 255], jnp.uint8),
        jnp.asarray([2**32 - 1, 0, 12345], jnp.uint32),
        jnp.asarray([True, False, True]),
    ):
        got = jax.jit(jax.vmap(fence))(v)
        assert got.dtype == v.dtype and got.shape == v.shape
        np.testing.assert_array_equal(np.asarray(got), np.asarray(v))


def test_length_matches_numpy_norm():
    rng = np.random.default_rng(0)
    for shape, axis in (((5, 3), -1), ((4, 2), -1), ((3, 6), 0), ((2,), -1)):
        v = rng.normal(size=shape).astype(np.float32)
        want = np.linalg.norm(v, axis=axis)
        np.testing.assert_allclose(np.asarray(length(jnp.asarray(v), axis)), want, rtol=1e-6)
        kept = length(jnp.asarray(v), axis, keepdims=True)
        assert kept.shape == np.expand_dims(want, axis).shape

"""Per-tick noise: `jax.random.uniform(jax.random.fold_in(key, tick), (n,))` bit for bit, with
the Threefry-2x32 rounds written out so XLA fuses them into one kernel.

JAX lowers Threefry on the CPU as a rolled 5-iteration loop (one small kernel per operation per
iteration); under `vmap` in the step that loop cost more than the rest of the arrow logic.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from sims.fusion import fence

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = np.uint32(0x1BD11BDA)


def _rotl(x: jax.Array, d: int) -> jax.Array:
    return (x << np.uint32(d)) | (x >> np.uint32(32 - d))


def threefry2x32(k0: jax.Array, k1: jax.Array, x0: jax.Array, x1: jax.Array):
    """The Threefry-2x32 hash (20 rounds) of the counter pair (x0, x1) under key (k0, k1)."""
    ks = (k0, k1, k0 ^ k1 ^ _PARITY)
    x0, x1 = x0 + ks[0], x1 + ks[1]
    for block in range(5):
        for r in _ROTATIONS[block % 2]:
            x0 = x0 + x1
            x1 = _rotl(x1, r) ^ x0
        x0 = x0 + ks[(block + 1) % 3]
        x1 = x1 + ks[(block + 2) % 3] + np.uint32(block + 1)
    return x0, x1


def tick_uniform(key: jax.Array, tick: jax.Array, n: int) -> jax.Array:
    """(n,) float32 uniform in [0, 1): equal to `uniform(fold_in(key, tick), (n,))` (a typed
    Threefry key; JAX's default partitionable bit generation)."""
    k0, k1 = jax.random.key_data(key)[0], jax.random.key_data(key)[1]
    zero = jnp.uint32(0)
    f0, f1 = threefry2x32(k0, k1, zero, tick.astype(jnp.uint32))  # fold_in: the new key
    f0, f1 = fence(f0), fence(f1)  # hashed once per world, not once per lane
    lo = jnp.arange(n, dtype=jnp.uint32)
    b0, b1 = threefry2x32(f0, f1, jnp.zeros((n,), jnp.uint32), lo)
    bits = b0 ^ b1
    floats = jax.lax.bitcast_convert_type((bits >> np.uint32(9)) | np.uint32(0x3F800000),
                                          jnp.float32)
    return fence(jnp.maximum(0.0, floats - 1.0))

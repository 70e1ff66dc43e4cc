"""Gather-free reads of small tables by a traced index.

Under `vmap` on XLA:CPU each gather is its own kernel; for tables of a few rows a
one-hot select fuses with its neighbours. Indices are assumed in range (out of range reads 0).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def take(table: jax.Array, index: jax.Array) -> jax.Array:
    """table[index] for a small table (n, ...) and an integer index of any shape."""
    table = jnp.asarray(table)
    n = table.shape[0]
    hot = index[..., None] == jnp.arange(n, dtype=index.dtype)  # index.shape + (n,)
    hot = hot.reshape(hot.shape + (1,) * (table.ndim - 1))
    if table.dtype == jnp.bool_:
        return jnp.any(hot & table, axis=index.ndim)
    return jnp.sum(jnp.where(hot, table, jnp.zeros((), table.dtype)), axis=index.ndim)


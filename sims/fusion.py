"""Fusion boundaries for XLA:CPU.

XLA:CPU fuses a chain of elementwise ops into every consumer and, inside a loop fusion,
recomputes the chain for each output element: a per-tick hash feeding a 4 x 4 gather runs 16
times per world. Reduces are the boundaries it keeps (`optimization_barrier` is dropped on CPU),
so `fence` routes a value through a reduce that changes nothing.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def fence(v: jax.Array) -> jax.Array:
    """`v` unchanged (bit for bit), computed once: an integer sum with a zero that XLA keeps."""
    if jnp.issubdtype(v.dtype, jnp.floating):
        bits = jax.lax.bitcast_convert_type(v, jnp.int32)
        return jax.lax.bitcast_convert_type(fence(bits), v.dtype)
    if v.dtype == jnp.bool_:
        return fence(v.astype(jnp.int32)) != 0
    return jnp.sum(jnp.stack([v, jnp.zeros_like(v)]), axis=0, dtype=v.dtype)

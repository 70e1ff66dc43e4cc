"""A circular replay buffer held in JAX arrays, so adding and sampling run inside the jit."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class ReplayBuffer:
    """`data` is a pytree of arrays with a leading axis of length `capacity`.

    `position` is the next slot to write; `size` how many slots hold data (<= capacity).
    """

    data: Any
    position: jax.Array
    size: jax.Array

    @property
    def capacity(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]


def buffer_init(example: Any, capacity: int) -> ReplayBuffer:
    """An empty buffer for items shaped like `example` (one unbatched item)."""
    if capacity < 1:
        raise ValueError(f"buffer capacity must be >= 1, got {capacity}")
    data = jax.tree.map(
        lambda x: jnp.zeros((capacity,) + jnp.shape(x), jnp.asarray(x).dtype), example
    )
    zero = jnp.zeros((), jnp.int32)
    return ReplayBuffer(data=data, position=zero, size=zero)


def buffer_add(buffer: ReplayBuffer, items: Any) -> ReplayBuffer:
    """Write a batch of items (leading axis n <= capacity), overwriting the oldest first."""
    n = jax.tree.leaves(items)[0].shape[0]
    cap = buffer.capacity
    if n > cap:
        raise ValueError(f"cannot add {n} items to a buffer of capacity {cap}")
    idx = (buffer.position + jnp.arange(n)) % cap
    data = jax.tree.map(lambda d, x: d.at[idx].set(x.astype(d.dtype)), buffer.data, items)
    return ReplayBuffer(
        data=data,
        position=(buffer.position + n) % cap,
        size=jnp.minimum(buffer.size + n, cap),
    )


def buffer_sample(key: jax.Array, buffer: ReplayBuffer, batch_size: int) -> Any:
    """`batch_size` items drawn uniformly, with replacement, from the filled slots."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return jax.tree.map(lambda d: d[idx], buffer.data)


def add_valid(buffer: ReplayBuffer, items: Any, valid: jax.Array) -> ReplayBuffer:
    """Write only the items where `valid` (leading axis n <= capacity), oldest overwritten
    first: valid items are moved to the front (stable) and the rest of the slots keep their
    data."""
    n = valid.shape[0]
    cap = buffer.capacity
    if n > cap:
        raise ValueError(f"cannot add {n} items to a buffer of capacity {cap}")
    order = jnp.argsort(~valid, stable=True)
    count = valid.sum(dtype=jnp.int32)
    write = jnp.arange(n) < count
    idx = (buffer.position + jnp.arange(n)) % cap

    def put(d: jax.Array, x: jax.Array) -> jax.Array:
        x = x[order].astype(d.dtype)
        keep = d[idx]
        w = write.reshape((n,) + (1,) * (x.ndim - 1))
        return d.at[idx].set(jnp.where(w, x, keep))

    data = jax.tree.map(put, buffer.data, items)
    return ReplayBuffer(data=data, position=(buffer.position + count) % cap,
                        size=jnp.minimum(buffer.size + count, cap))

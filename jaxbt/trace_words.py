"""A tick's trace packed into 32-bit words: three bitsets over the nodes (ticked, returned
SUCCESS, returned RUNNING), node i at bit i % 32 of word i // 32.

A consumer that reads every node's flags on every tick (a checksum, a stored trace for
display) touches 3 words per 32 nodes instead of two arrays of n bytes; `unpack` gives the
per-node arrays back (`Trace.ticked`, `Trace.status`) where they are wanted.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from jaxbt.status import FAILURE, INVALID, RUNNING, STATUS_DTYPE, SUCCESS

WORD_BITS = 32

ROWS = ("ticked", "success", "running")
"""The rows of a trace's words, in order."""


def word_count(n: int) -> int:
    """Words per bitset over n nodes."""
    return -(-n // WORD_BITS)


def pack_flags(flags: list[Any]) -> jax.Array:
    """uint32[word_count(n)] from n per-node flags (Python bools or traced bool scalars), built
    elementwise: stacking n scalars makes XLA emit one kernel per node under vmap."""
    words = []
    for start in range(0, len(flags), WORD_BITS):
        word: Any = jnp.uint32(0)
        for bit, flag in enumerate(flags[start:start + WORD_BITS]):
            if flag is True:
                word = word | jnp.uint32(1 << bit)
            elif flag is not False:
                word = word | (jnp.asarray(flag, jnp.uint32) << jnp.uint32(bit))
        words.append(jnp.asarray(word, jnp.uint32))
    if not words:
        return jnp.zeros((0,), jnp.uint32)
    return jnp.stack(words)


def pack_array(flags: jax.Array) -> jax.Array:
    """uint32[..., word_count(n)] from bool[..., n]."""
    n = flags.shape[-1]
    if n == 0:
        return jnp.zeros(flags.shape[:-1] + (0,), jnp.uint32)
    width = word_count(n) * WORD_BITS
    padded = jnp.pad(flags.astype(jnp.uint32), [(0, 0)] * (flags.ndim - 1) + [(0, width - n)])
    grouped = padded.reshape(flags.shape[:-1] + (word_count(n), WORD_BITS))
    shifts = jnp.arange(WORD_BITS, dtype=jnp.uint32)
    return jnp.bitwise_or.reduce(grouped << shifts, axis=-1)


def unpack_flags(words: jax.Array, n: int) -> jax.Array:
    """bool[..., n] from uint32[..., word_count(n)]."""
    shifts = jnp.arange(WORD_BITS, dtype=jnp.uint32)
    bits = (words[..., :, None] >> shifts) & jnp.uint32(1)
    return bits.reshape(words.shape[:-1] + (-1,))[..., :n].astype(bool)


def status_codes(ticked: jax.Array, success: jax.Array, running: jax.Array) -> jax.Array:
    """Per node: SUCCESS, RUNNING or FAILURE where ticked, INVALID elsewhere."""
    code = jnp.where(success, jnp.int8(SUCCESS),
                     jnp.where(running, jnp.int8(RUNNING), jnp.int8(FAILURE)))
    return jnp.where(ticked, code, jnp.int8(INVALID)).astype(STATUS_DTYPE)


def pack_trace(ticked: jax.Array, status: jax.Array) -> jax.Array:
    """uint32[..., 3, word_count(n)] from per-node ticked (bool[..., n]) and status arrays."""
    return jnp.stack([pack_array(ticked), pack_array(ticked & (status == SUCCESS)),
                      pack_array(ticked & (status == RUNNING))], axis=-2)


def unpack(words: jax.Array, n: int) -> tuple[jax.Array, jax.Array]:
    """(ticked bool[..., n], status int8[..., n]) from a trace's words (uint32[..., 3, W])."""
    ticked, success, running = (unpack_flags(words[..., r, :], n) for r in range(len(ROWS)))
    return ticked, status_codes(ticked, success, running)


__all__ = ["ROWS", "WORD_BITS", "pack_array", "pack_flags", "pack_trace", "status_codes",
           "unpack", "unpack_flags", "word_count"]

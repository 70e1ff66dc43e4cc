"""Replay buffer: circular writes against a deque reference, sampling only filled slots."""

from collections import deque

import jax
import jax.numpy as jnp
import numpy as np

from train.algos.buffers import buffer_add, buffer_init, buffer_sample


def _item(v):
    return {"x": jnp.full((2,), v, jnp.float32), "a": jnp.asarray(v, jnp.int32)}


def test_circular_writes_match_a_deque():
    cap = 5
    buf = buffer_init(_item(0), cap)
    ref = deque(maxlen=cap)
    add = jax.jit(buffer_add)
    value = 1
    for n in (3, 3, 1, 4):
        batch = {"x": jnp.stack([jnp.full((2,), value + i, jnp.float32) for i in range(n)]),
                 "a": jnp.arange(value, value + n, dtype=jnp.int32)}
        buf = add(buf, batch)
        ref.extend(range(value, value + n))
        value += n
        assert int(buf.size) == len(ref)
        stored = sorted(np.asarray(buf.data["a"][: int(buf.size)]).tolist())
        assert stored == sorted(ref)
    # 11 items through 5 slots: the oldest write position has wrapped to 11 % 5 = 1
    assert int(buf.position) == 11 % cap
    np.testing.assert_array_equal(buf.data["a"], [11, 7, 8, 9, 10])
    np.testing.assert_array_equal(buf.data["x"][:, 0], [11, 7, 8, 9, 10])


def test_sampling_draws_only_filled_slots_roughly_uniformly():
    buf = buffer_init(_item(0), 100)
    buf = buffer_add(buf, {"x": jnp.ones((3, 2)), "a": jnp.array([7, 8, 9], jnp.int32)})
    sample = jax.jit(buffer_sample, static_argnums=2)(jax.random.key(0), buf, 3000)
    values, counts = np.unique(np.asarray(sample["a"]), return_counts=True)
    assert values.tolist() == [7, 8, 9]
    assert counts.min() > 850  # each near 1000 of 3000
    assert sample["x"].shape == (3000, 2)


def test_same_key_same_sample_and_keys_differ():
    buf = buffer_add(buffer_init(_item(0), 50),
                     {"x": jnp.zeros((50, 2)), "a": jnp.arange(50, dtype=jnp.int32)})
    a = buffer_sample(jax.random.key(1), buf, 16)["a"]
    b = buffer_sample(jax.random.key(1), buf, 16)["a"]
    c = buffer_sample(jax.random.key(2), buf, 16)["a"]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)

"""jaxbt.trace_words: the packed trace against a bit-by-bit Python reference, round trips, and
a compiled tree's words under vmap (the scalar and the table tick)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_compile_random import bitsets

import jaxbt as bt
from jaxbt import trace_words as tw


@pytest.mark.parametrize("n", [1, 5, 31, 32, 33, 64, 70])
def test_pack_array_and_flags_match_bit_by_bit_reference(n: int) -> None:
    rng = np.random.default_rng(n)
    ticked = rng.random((4, n)) < 0.6
    status = np.where(ticked, rng.integers(1, 4, (4, n)), 0).astype(np.int8)
    want = bitsets(ticked, status)
    np.testing.assert_array_equal(tw.pack_trace(jnp.asarray(ticked), jnp.asarray(status)), want)
    np.testing.assert_array_equal(tw.pack_array(jnp.asarray(ticked)), want[:, 0])
    flags = [bool(f) for f in ticked[0]]
    flags[0] = jnp.asarray(flags[0])  # a traced flag among Python bools
    np.testing.assert_array_equal(tw.pack_flags(flags), want[0, 0])
    back_ticked, back_status = tw.unpack(jnp.asarray(want), n)
    np.testing.assert_array_equal(back_ticked, ticked)
    np.testing.assert_array_equal(back_status, status)
    assert back_status.dtype == jnp.int8


def test_word_count_and_empty() -> None:
    assert [tw.word_count(n) for n in (0, 1, 32, 33)] == [0, 1, 1, 2]
    assert tw.pack_flags([]).shape == (0,)
    assert tw.pack_array(jnp.zeros((2, 0), bool)).shape == (2, 0)


def _fight_tree() -> bt.Node:
    near = bt.Condition("near", lambda obs, bb: obs["d"] < 2.0)
    hit = bt.Action("hit", lambda obs, bb: bt.act(bt.SUCCESS, attack=1))
    walk = bt.Action("walk", lambda obs, bb: bt.act(bt.RUNNING, forward=1))
    return bt.Fallback([bt.Sequence([near, hit]), walk])


@pytest.mark.parametrize("table", [False, True])
def test_compiled_words_unpack_to_the_trace_under_vmap(table: bool) -> None:
    tree = bt.compile(_fight_tree(), obs={"d": jnp.float32(0)},
                      command={"attack": jnp.int32(0), "forward": jnp.int32(0)}, table=table)
    worlds = 6
    tick = jax.jit(jax.vmap(tree.tick, in_axes=(None, 0, 0, 0)))
    keys = jax.random.split(jax.random.key(0), worlds)
    state = jax.vmap(tree.init)(keys)
    out = tick(None, state, {"d": jnp.linspace(0.0, 4.0, worlds)}, keys)
    assert out.trace.words.shape == (worlds, 3, 1)
    np.testing.assert_array_equal(out.trace.words, bitsets(out.trace.ticked, out.trace.status))
    ticked, status = tw.unpack(out.trace.words, len(tree.nodes))
    np.testing.assert_array_equal(ticked, out.trace.ticked)
    np.testing.assert_array_equal(status, out.trace.status)
    assert set(np.unique(out.trace.status[:, 0])) == {bt.SUCCESS, bt.RUNNING}

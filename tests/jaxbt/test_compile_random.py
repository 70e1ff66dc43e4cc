"""Random trees of every node kind: the compiled tick (jitted, vmapped over worlds, scanned over
ticks) equals the reference interpreter run world by world, tick by tick; eager equals jitted."""

from __future__ import annotations

import contextlib

import jax
import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from strategies import (
    ENTRIES,
    TreeBuilder,
    command_template,
    example_obs,
    random_schedule,
    tree_specs,
)

import jaxbt as bt
from jaxbt.learning import action_nvec
from jaxbt.reference import reference

WORLDS, TICKS = 3, 10


def build(spec: tuple) -> bt.CompiledTree:
    try:
        tree = TreeBuilder().build(spec)
    except OverflowError:
        assume(False)
    return bt.compile(tree, obs=example_obs(), command=command_template(), blackboard=ENTRIES)


def run_compiled(tree: bt.CompiledTree, schedule: dict, keys: jax.Array) -> bt.TickOut:
    """Scan the vmapped tick over the schedule: outputs stacked as (ticks, worlds, ...)."""
    def body(state, xs):
        obs, key = xs
        out = jax.vmap(lambda s, o, k: tree.tick(None, s, o, k))(state, obs, key)
        return out.state, out

    state = jax.vmap(tree.init)(keys[0])
    _, outs = jax.lax.scan(body, state, (schedule, keys))
    return outs


def pick(tree_out, t: int, w: int):
    return jax.tree.map(lambda x: x[t, w], tree_out)


def bitsets(ticked: np.ndarray, status: np.ndarray) -> np.ndarray:
    """The trace's words computed bit by bit in Python: rows ticked, SUCCESS, RUNNING; node i at
    bit i % 32 of word i // 32."""
    ticked, status = np.asarray(ticked, bool), np.asarray(status)
    n = ticked.shape[-1]
    rows = (ticked, ticked & (status == bt.SUCCESS), ticked & (status == bt.RUNNING))
    words = np.zeros(ticked.shape[:-1] + (3, -(-n // 32)), np.uint32)
    for r, flags in enumerate(rows):
        for i in range(n):
            words[..., r, i // 32] |= flags[..., i].astype(np.uint32) << np.uint32(i % 32)
    return words


def assert_tick_equal(tree: bt.CompiledTree, got, want, where: str) -> None:
    np.testing.assert_array_equal(got.trace.ticked, want.trace.ticked, err_msg=f"{where} ticked")
    np.testing.assert_array_equal(got.trace.status, want.trace.status, err_msg=f"{where} trace")
    np.testing.assert_array_equal(got.trace.words, bitsets(want.trace.ticked, want.trace.status),
                                  err_msg=f"{where} trace words")
    assert int(got.status) == int(want.status), where
    for field in want.command:
        np.testing.assert_array_equal(got.command[field], want.command[field],
                                      err_msg=f"{where} command {field}")
    np.testing.assert_array_equal(got.state.cursor, want.state.cursor, err_msg=f"{where} cursor")
    np.testing.assert_array_equal(got.state.counter, want.state.counter,
                                  err_msg=f"{where} counter")
    for part in ("blackboard", "known", "age"):
        for name, value in getattr(want.state, part).items():
            np.testing.assert_array_equal(getattr(got.state, part)[name], value,
                                          err_msg=f"{where} {part}[{name}]")
    for info in tree.learning_nodes:
        g, w = got.trace.learning[info.name], want.trace.learning[info.name]
        assert bool(g.ticked) == bool(w.ticked), f"{where} {info.path} ticked"
        if bool(w.ticked):
            np.testing.assert_allclose(g.obs, w.obs, atol=1e-6, err_msg=f"{where} {info.path}")
            np.testing.assert_array_equal(g.action, w.action, err_msg=f"{where} {info.path}")
            np.testing.assert_array_equal(g.mask, w.mask, err_msg=f"{where} {info.path}")


def assert_masks_respected(tree: bt.CompiledTree, out) -> None:
    """The default policy never picks a masked action where an unmasked one exists."""
    for info in tree.learning_nodes:
        lt = out.trace.learning[info.name]
        nvec = action_nvec(info.node)
        offsets = np.cumsum((0,) + nvec)
        actions = np.atleast_1d(np.asarray(lt.action))
        for g in range(len(nvec)):
            group = np.asarray(lt.mask)[offsets[g]:offsets[g + 1]]
            if group.any():
                assert group[actions[g]], f"{info.path} picked masked action {actions[g]}"


def run_reference(tree: bt.CompiledTree, schedule: dict, keys: jax.Array, w: int | None):
    """The reference interpreter over every tick of one world (w None: unbatched schedule)."""
    ref = reference(tree)
    state = tree.init()
    outs = []
    for t in range(keys.shape[0]):
        obs = {k: (v[t] if w is None else v[t, w]) for k, v in schedule.items()}
        out = ref.tick(None, state, obs, keys[t] if w is None else keys[t, w])
        outs.append(out)
        state = out.state
    return outs


def assert_batched_equals_reference(tree: bt.CompiledTree, seed: int) -> tuple:
    """jit(scan(vmap(tick))) over WORLDS worlds equals the reference world by world, tick by
    tick; returns (schedule, keys, outputs) for further checks."""
    schedule = random_schedule(np.random.default_rng(seed), TICKS, WORLDS)
    keys = jax.random.split(jax.random.key(seed), (TICKS, WORLDS))
    outs = jax.tree.map(np.asarray, jax.jit(run_compiled, static_argnums=0)(tree, schedule, keys))
    for w in range(WORLDS):
        for t, want in enumerate(run_reference(tree, schedule, keys, w)):
            assert_tick_equal(tree, pick(outs, t, w), want, f"world {w} tick {t}")
    return schedule, keys, outs


@settings(deadline=None, max_examples=12,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(spec=tree_specs(40), seed=st.integers(0, 2**31 - 1))
def test_compiled_equals_reference_every_tick(spec: tuple, seed: int) -> None:
    """One world, eager tick (op by op; fast to start for each new tree) vs the reference."""
    tree = build(spec)
    schedule = random_schedule(np.random.default_rng(seed), TICKS)
    keys = jax.random.split(jax.random.key(seed), TICKS)
    state = tree.init(keys[0])
    for t, want in enumerate(run_reference(tree, schedule, keys, None)):
        out = tree.tick(None, state, {k: v[t] for k, v in schedule.items()}, keys[t])
        got = jax.tree.map(np.asarray, out)
        assert_tick_equal(tree, got, want, f"tick {t}")
        assert_masks_respected(tree, got)
        state = out.state


@settings(deadline=None, max_examples=3,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(spec=tree_specs(20), seed=st.integers(0, 2**31 - 1))
def test_jitted_vmapped_scanned_equals_per_world(spec: tuple, seed: int) -> None:
    """jit(scan(vmap(tick))) over several worlds equals the reference run world by world,
    and equals the eager unbatched tick."""
    tree = build(spec)
    schedule, keys, outs = assert_batched_equals_reference(tree, seed)
    state = tree.init(keys[0, 0])
    for t in range(2):
        eager = tree.tick(None, state, {k: v[t, 0] for k, v in schedule.items()}, keys[t, 0])
        assert_tick_equal(tree, jax.tree.map(np.asarray, eager), pick(outs, t, 0), f"eager {t}")
        state = eager.state


def test_trees_of_forty_nodes_are_generated() -> None:
    """The strategy reaches the tree sizes the issue asks for (~40 nodes)."""
    sizes = []

    @settings(max_examples=60, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(spec=tree_specs(40))
    def collect(spec):
        with contextlib.suppress(OverflowError):
            sizes.append(len(bt.iter_nodes(TreeBuilder().build(spec))))

    collect()
    assert max(sizes) >= 30

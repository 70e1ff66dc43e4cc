"""The table-driven tick (jaxbt/table.py, chosen for big trees) on random trees of the kinds it
supports: equal to the reference interpreter every tick, eager and jit(scan(vmap))."""

from __future__ import annotations

import jax
import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from strategies import (
    COMPOSITES,
    ENTRIES,
    STATUS_MAPS,
    TreeBuilder,
    _spec,
    command_template,
    example_obs,
    random_schedule,
)
from test_compile_random import (
    TICKS,
    assert_batched_equals_reference,
    assert_tick_equal,
    run_reference,
)

import jaxbt as bt

TABLE_LEAVES = ["cond", "action", "const_success", "const_running", "bb_cond"]


def table_specs(max_nodes: int) -> st.SearchStrategy:
    return st.integers(1, max_nodes).flatmap(
        lambda b: _spec(b, TABLE_LEAVES, COMPOSITES + ["sub"], STATUS_MAPS, True))


def build(spec: tuple, table: bool = True) -> bt.CompiledTree:
    try:
        tree = TreeBuilder().build(spec)
    except OverflowError:
        assume(False)
    return bt.compile(tree, obs=example_obs(), command=command_template(), blackboard=ENTRIES,
                      table=table)


@settings(deadline=None, max_examples=12,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(spec=table_specs(40), seed=st.integers(0, 2**31 - 1))
def test_table_tick_equals_reference_every_tick(spec: tuple, seed: int) -> None:
    """One world, the tick jitted (the table's gathers are many small ops: eager, each new
    tree's shapes compile op by op) against the reference."""
    tree = build(spec)
    assert tree.table is not None
    schedule = random_schedule(np.random.default_rng(seed), TICKS)
    keys = jax.random.split(jax.random.key(seed), TICKS)
    state = tree.init(keys[0])
    tick = jax.jit(tree.tick)
    for t, want in enumerate(run_reference(tree, schedule, keys, None)):
        out = tick(None, state, {k: v[t] for k, v in schedule.items()}, keys[t])
        assert_tick_equal(tree, jax.tree.map(np.asarray, out), want, f"tick {t}")
        state = out.state


@settings(deadline=None, max_examples=3,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(spec=table_specs(30), seed=st.integers(0, 2**31 - 1))
def test_table_tick_jitted_vmapped_equals_reference(spec: tuple, seed: int) -> None:
    assert_batched_equals_reference(build(spec), seed)


def test_unsupported_kinds_use_the_scalar_tick() -> None:
    """Trees with counters or blackboard writes have no table form and still tick correctly."""
    spec = ("seq", False, [("repeat", 2, ("action",)), ("bb_action",), ("cond",)])
    tree = build(spec)
    assert tree.table is None
    spec = ("fb", True, [("cond",), ("bb_action",), ("action",)])
    tree = build(spec)  # the plan exists; the blackboard write is found while tracing
    schedule = random_schedule(np.random.default_rng(0), TICKS)
    keys = jax.random.split(jax.random.key(0), TICKS)
    state = tree.init(keys[0])
    for t, want in enumerate(run_reference(tree, schedule, keys, None)):
        out = tree.tick(None, state, {k: v[t] for k, v in schedule.items()}, keys[t])
        assert_tick_equal(tree, jax.tree.map(np.asarray, out), want, f"tick {t}")
        state = out.state

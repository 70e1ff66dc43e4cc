"""BT.CPP's node kinds (jaxbt/kinds.py) on hand-written schedules whose outcome follows from
BT.CPP v4's source; the compiled tick and the reference interpreter both give it. Random trees
of these kinds are checked against the reference in test_compile_random.py."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from strategies import btcpp_specs, random_schedule
from test_compile_random import (
    TICKS,
    assert_batched_equals_reference,
    assert_tick_equal,
    build,
    run_reference,
)

import jaxbt as bt
from jaxbt.reference import reference

S, F, R = int(bt.SUCCESS), int(bt.FAILURE), int(bt.RUNNING)
N = 4


def leaf(k: int) -> bt.Action:
    return bt.Action(f"a{k}", lambda o, b, k=k: bt.act(o["status"][k]))


def run(tree: bt.Node, schedule: list[list[int]]) -> list[tuple[int, set[str]]]:
    """Per tick: the root's status and the names of the leaves ticked, from the compiled tick;
    asserts the reference interpreter gives the same."""
    compiled = bt.compile(tree, obs={"status": jnp.ones(N, jnp.int32)})
    ref = reference(compiled)
    state = ref_state = compiled.init()
    leaves = [i for i, info in enumerate(compiled.nodes) if info.name.startswith("a")]
    out = []
    for statuses in schedule:
        obs = {"status": jnp.asarray(statuses + [S] * (N - len(statuses)), jnp.int32)}
        got = compiled.tick(None, state, obs)
        want = ref.tick(None, ref_state, obs)
        np.testing.assert_array_equal(got.trace.status, want.trace.status)
        np.testing.assert_array_equal(got.state.counter, want.state.counter)
        np.testing.assert_array_equal(got.state.cursor, want.state.cursor)
        state, ref_state = got.state, want.state
        ticked = {compiled.nodes[i].name for i in leaves if bool(got.trace.ticked[i])}
        out.append((int(got.status), ticked))
    return out


def test_sequence_with_memory_resumes_at_the_failed_child_and_yields_after_instant_success():
    tree = bt.SequenceWithMemory([leaf(0), leaf(1), leaf(2)])
    got = run(tree, [[S], [S, F], [F, S], [F, S, R], [F, F, S], [S, R]])
    assert got == [
        (R, {"a0"}),          # a0 succeeded on its first tick: BT.CPP's wake-up return
        (F, {"a1"}),          # a1 fails; the cursor stays on it
        (R, {"a1"}),          # restarts at a1, not a0
        (R, {"a2"}),
        (S, {"a2"}),          # a2 was running: its success ends the sequence at once
        (R, {"a0"}),          # reset after the success
    ]


def test_sequence_with_memory_keeps_its_cursor_when_halted():
    gate = bt.Condition("gate", lambda o, b: o["status"][3] == S)
    tree = bt.Sequence([gate, bt.SequenceWithMemory([leaf(0), leaf(1)])])
    got = run(tree, [[S, R, S, S], [S, S, S, F], [S, S, S, S]])
    assert got == [(R, {"a0"}), (F, set()), (S, {"a1"})]


def test_parallel_memory_does_not_retick_finished_children_and_exits_early():
    tree = bt.ParallelMemory([leaf(0), leaf(1)], success_count=-1, failure_count=1)
    assert run(tree, [[S, R], [F, S]]) == [(R, {"a0", "a1"}), (S, {"a1"})]
    assert run(tree, [[F, S]]) == [(F, {"a0"})]  # the failure decides before a1 is ticked
    one = bt.ParallelMemory([leaf(0), leaf(1), leaf(2)], success_count=1, failure_count=-1)
    assert run(one, [[R, S, S]]) == [(S, {"a0", "a1"})]
    # 2 of 3 needed: after two failures success is impossible
    two = bt.ParallelMemory([leaf(0), leaf(1), leaf(2)], success_count=2, failure_count=3)
    assert run(two, [[F, F, S]]) == [(F, {"a0", "a1"})]


def test_parallel_all_waits_for_every_child():
    tree = bt.ParallelMemory([leaf(0), leaf(1)], failure_count=1, wait_all=True)
    assert run(tree, [[F, R], [S, S]]) == [(R, {"a0", "a1"}), (F, {"a1"})]
    lenient = bt.ParallelMemory([leaf(0), leaf(1)], failure_count=2, wait_all=True)
    assert run(lenient, [[F, R], [S, S]]) == [(R, {"a0", "a1"}), (S, {"a1"})]


def test_if_then_else_commits_to_a_branch_and_while_do_else_does_not():
    ite = bt.IfThenElse([leaf(0), leaf(1), leaf(2)])
    assert run(ite, [[S, R], [F, F], [F, S, S]]) == [
        (R, {"a0", "a1"}), (F, {"a1"}), (S, {"a0", "a2"})]  # then's FAILURE is returned
    assert run(ite, [[R], [S, S]]) == [(R, {"a0"}), (S, {"a0", "a1"})]
    assert run(bt.IfThenElse([leaf(0), leaf(1)]), [[F, S]]) == [(F, {"a0"})]
    wde = bt.IfThenElse([leaf(0), leaf(1), leaf(2)], memory=False)
    assert run(wde, [[S, R], [F, F, R], [S, S]]) == [
        (R, {"a0", "a1"}), (R, {"a0", "a2"}), (S, {"a0", "a1"})]


def test_run_once_returns_its_first_result_forever():
    tree = bt.Sequence([bt.RunOnce(leaf(0)), leaf(1)])
    assert run(tree, [[R], [F], [S, S]]) == [(R, {"a0"}), (F, {"a0"}), (F, set())]


def test_time_limit_fails_on_the_tick_after_its_budget_without_ticking_the_child():
    tree = bt.TimeLimit(leaf(0), 2)
    assert run(tree, [[R], [R], [R], [R]]) == [
        (R, {"a0"}), (R, {"a0"}), (F, set()), (R, {"a0"})]
    assert run(tree, [[R], [S], [R]]) == [(R, {"a0"}), (S, {"a0"}), (R, {"a0"})]


@pytest.mark.parametrize("make", [
    lambda: bt.IfThenElse([leaf(0)]),
    lambda: bt.ParallelMemory([leaf(0)], success_count=2),
    lambda: bt.ParallelMemory([leaf(0)] * 16),
    lambda: bt.TimeLimit(leaf(0), 0),
])
def test_bad_parameters_are_refused_when_built(make):
    with pytest.raises(bt.TreeError):
        make()


@settings(deadline=None, max_examples=25,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(spec=btcpp_specs(30), seed=st.integers(0, 2**31 - 1))
def test_random_btcpp_trees_compiled_equal_reference(spec: tuple, seed: int) -> None:
    """Trees made mostly of these kinds: the eager compiled tick equals the reference."""
    tree = build(spec)
    schedule = random_schedule(np.random.default_rng(seed), TICKS)
    keys = jax.random.split(jax.random.key(seed), TICKS)
    state = tree.init()
    for t, want in enumerate(run_reference(tree, schedule, keys, None)):
        out = tree.tick(None, state, {k: v[t] for k, v in schedule.items()}, keys[t])
        assert_tick_equal(tree, jax.tree.map(np.asarray, out), want, f"tick {t}")
        state = out.state


@settings(deadline=None, max_examples=2,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(spec=btcpp_specs(20), seed=st.integers(0, 2**31 - 1))
def test_random_btcpp_trees_jitted_vmapped_equal_reference(spec: tuple, seed: int) -> None:
    assert_batched_equals_reference(build(spec), seed)

"""Differential test against py_trees: random trees of the kinds both libraries have
(Sequence and Selector with and without memory, Parallel succeeding on all, Inverter and the
XIsY remaps) return the same status at every ticked node, tick by tick."""

from __future__ import annotations

from typing import Any

import jax
import numpy as np
import py_trees
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from strategies import TreeBuilder, command_template, example_obs, py_trees_specs, random_schedule

import jaxbt as bt

TICKS = 10
TO_PY_TREES = {bt.SUCCESS: py_trees.common.Status.SUCCESS,
               bt.FAILURE: py_trees.common.Status.FAILURE,
               bt.RUNNING: py_trees.common.Status.RUNNING}
FROM_PY_TREES = {v: int(k) for k, v in TO_PY_TREES.items()}
DECORATORS = {cls: getattr(py_trees.decorators, cls.__name__)
              for cls in (bt.Inverter, bt.RunningIsFailure, bt.RunningIsSuccess,
                          bt.FailureIsSuccess, bt.FailureIsRunning, bt.SuccessIsFailure,
                          bt.SuccessIsRunning)}


class ScheduledLeaf(py_trees.behaviour.Behaviour):
    """A py_trees leaf that returns what the jaxbt leaf returns on the current observation."""

    def __init__(self, node: bt.Node, world: dict[str, Any]) -> None:
        super().__init__(name=node.name)
        self.node = node
        self.world = world

    def update(self) -> py_trees.common.Status:
        out = self.node.fn(self.world["obs"], {})
        if isinstance(self.node, bt.Condition):
            return TO_PY_TREES[bt.SUCCESS if bool(out) else bt.FAILURE]
        return TO_PY_TREES[int(out.status)]


def to_py_trees(node: bt.Node, world: dict[str, Any], order: list) -> py_trees.behaviour.Behaviour:
    """Build the py_trees twin; `order` collects its behaviours in jaxbt's depth-first order."""
    index = len(order)
    order.append(None)
    if isinstance(node, (bt.Condition, bt.Action)):
        twin = ScheduledLeaf(node, world)
    elif isinstance(node, bt.Sequence):
        kids = [to_py_trees(c, world, order) for c in node.children]
        twin = py_trees.composites.Sequence(node.name, memory=node.memory, children=kids)
    elif isinstance(node, bt.Fallback):
        kids = [to_py_trees(c, world, order) for c in node.children]
        twin = py_trees.composites.Selector(node.name, memory=node.memory, children=kids)
    elif isinstance(node, bt.Parallel):
        assert node.threshold == len(node.children)
        kids = [to_py_trees(c, world, order) for c in node.children]
        policy = py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=False)
        twin = py_trees.composites.Parallel(node.name, policy=policy, children=kids)
    elif type(node) in DECORATORS:
        twin = DECORATORS[type(node)](name=node.name, child=to_py_trees(node.child, world, order))
    else:
        raise TypeError(f"no py_trees twin for {node.kind}")
    order[index] = twin
    return twin


@settings(deadline=None, max_examples=15,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(spec=py_trees_specs(40), seed=st.integers(0, 2**31 - 1))
def test_statuses_agree_with_py_trees_tick_by_tick(spec: tuple, seed: int) -> None:
    try:
        tree = TreeBuilder().build(spec)
    except OverflowError:
        assume(False)
    compiled = bt.compile(tree, obs=example_obs(), command=command_template())
    world: dict[str, Any] = {}
    order: list = []
    twin = to_py_trees(tree, world, order)
    index_of = {id(b): i for i, b in enumerate(order)}
    schedule = random_schedule(np.random.default_rng(seed), TICKS)
    state = compiled.init()
    for t in range(TICKS):
        obs = {k: v[t] for k, v in schedule.items()}
        world["obs"] = obs
        theirs = {}
        for behaviour in twin.tick():  # yields each behaviour right after it updates
            theirs[index_of[id(behaviour)]] = FROM_PY_TREES[behaviour.status]
        out = compiled.tick(None, state, obs, None)
        state = out.state
        ticked = np.asarray(out.trace.ticked)
        status = np.asarray(out.trace.status)
        ours = {i: int(status[i]) for i in np.flatnonzero(ticked)}
        assert ours == theirs, f"tick {t}: jaxbt {ours} vs py_trees {theirs}"
        assert int(out.status) == FROM_PY_TREES[twin.status]


def test_py_trees_twin_of_figure_13_like_tree_runs() -> None:
    """Sanity check of the harness itself on a hand-built tree with a known outcome."""
    builder = TreeBuilder()
    tree = bt.Sequence([builder.condition(), bt.Fallback([builder.condition(), builder.action()])])
    world: dict[str, Any] = {}
    twin = to_py_trees(tree, world, [])
    obs = {k: np.asarray(v) for k, v in example_obs().items()}
    obs["flag"] = np.array([True, False] + [False] * (len(obs["flag"]) - 2))
    obs["status"] = np.full_like(obs["status"], int(bt.RUNNING))
    world["obs"] = obs
    list(twin.tick())
    assert twin.status == py_trees.common.Status.RUNNING
    compiled = bt.compile(tree, obs=example_obs(), command=command_template())
    out = compiled.tick(None, compiled.init(), jax.tree.map(np.asarray, obs), None)
    assert int(out.status) == bt.RUNNING and int(out.command["c2"]) == 2

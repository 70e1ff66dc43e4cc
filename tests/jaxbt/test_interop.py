"""jaxbt.from_py_trees: random py_trees trees converted to jaxbt tick the same statuses at
every node, tick by tick, as py_trees itself (the harness of test_py_trees_agree.py)."""

from __future__ import annotations

from typing import Any

import numpy as np
import py_trees
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from strategies import (
    TreeBuilder,
    command_template,
    example_obs,
    py_trees_convertible_specs,
    random_schedule,
)
from test_py_trees_agree import DECORATORS, FROM_PY_TREES, TICKS, ScheduledLeaf

import jaxbt as bt


def py_trees_twin(node: bt.Node, world: dict[str, Any]) -> py_trees.behaviour.Behaviour:
    """A py_trees tree for a jaxbt spec tree, with Repeat, Retry and PassThrough as well."""
    if isinstance(node, (bt.Repeat, bt.Retry)):
        cls = py_trees.decorators.Repeat if isinstance(node, bt.Repeat) else \
            py_trees.decorators.Retry
        kw = {"num_success": node.n} if isinstance(node, bt.Repeat) else {"num_failures": node.n}
        return cls(name=f"{node.kind}{node.n}", child=py_trees_twin(node.child, world), **kw)
    if isinstance(node, bt.SubTree):
        return py_trees.decorators.PassThrough(name=node.name,
                                               child=py_trees_twin(node.child, world))
    if isinstance(node, (bt.Condition, bt.Action)):
        return ScheduledLeaf(node, world)
    kids = [py_trees_twin(c, world) for c in node.children]
    if isinstance(node, bt.Sequence):
        return py_trees.composites.Sequence(f"seq{id(node)}", memory=node.memory, children=kids)
    if isinstance(node, bt.Fallback):
        return py_trees.composites.Selector(f"sel{id(node)}", memory=node.memory, children=kids)
    if isinstance(node, bt.Parallel):
        policy = py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=False)
        return py_trees.composites.Parallel("par", policy=policy, children=kids)
    return DECORATORS[type(node)](name=node.name, child=py_trees_twin(node.child, world))


def depth_first(b: py_trees.behaviour.Behaviour) -> list:
    return [b] + [x for c in b.children for x in depth_first(c)]


@settings(deadline=None, max_examples=25,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(spec=py_trees_convertible_specs(40), seed=st.integers(0, 2**31 - 1))
def test_converted_py_trees_tick_like_py_trees(spec: tuple, seed: int) -> None:
    try:
        original = TreeBuilder().build(spec)
    except OverflowError:
        assume(False)
    world: dict[str, Any] = {}
    theirs_root = py_trees_twin(original, world)
    tree = bt.from_py_trees(theirs_root, leaves=lambda b: b.node)
    compiled = bt.compile(tree, obs=example_obs(), command=command_template())
    order = depth_first(theirs_root)
    assert len(order) == len(compiled.nodes)
    assert [b.name for b in order] == [info.name for info in compiled.nodes]
    index_of = {id(b): i for i, b in enumerate(order)}
    schedule = random_schedule(np.random.default_rng(seed), TICKS)
    state = compiled.init()
    for t in range(TICKS):
        obs = {k: v[t] for k, v in schedule.items()}
        world["obs"] = obs
        theirs = {index_of[id(b)]: FROM_PY_TREES[b.status] for b in theirs_root.tick()}
        out = compiled.tick(None, state, obs, None)
        state = out.state
        ticked = np.asarray(out.trace.ticked)
        ours = {i: int(np.asarray(out.trace.status)[i]) for i in np.flatnonzero(ticked)}
        assert ours == theirs, f"tick {t}: jaxbt {ours} vs py_trees {theirs}"


def test_names_and_leaf_mapping_by_name() -> None:
    a = bt.Action("go", lambda o, b: bt.act(bt.RUNNING))
    c = bt.Condition("ok?", lambda o, b: o["flag"][0])
    root = py_trees.composites.Selector("pick", memory=True, children=[
        py_trees.decorators.Inverter("not", child=py_trees.behaviours.Success("ok?")),
        py_trees.behaviours.Running("go")])
    tree = bt.from_py_trees(root, leaves={"ok?": c, "go": lambda b: a})
    assert isinstance(tree, bt.Fallback) and tree.memory and tree.name == "pick"
    assert isinstance(tree.children[0], bt.Inverter) and tree.children[0].child is c
    assert tree.children[1] is a


@pytest.mark.parametrize("make", [
    lambda: py_trees.composites.Parallel(
        "p", policy=py_trees.common.ParallelPolicy.SuccessOnOne(),
        children=[py_trees.behaviours.Success("x")]),
    lambda: py_trees.decorators.Timeout("t", child=py_trees.behaviours.Success("x")),
    lambda: py_trees.composites.Sequence("s", memory=False,
                                         children=[py_trees.behaviours.Success("missing")]),
])
def test_unconvertible_trees_are_refused_with_the_path(make) -> None:
    with pytest.raises(bt.TreeError, match="root"):
        bt.from_py_trees(make(), leaves={"x": bt.Action("x", lambda o, b: bt.act(bt.SUCCESS))})

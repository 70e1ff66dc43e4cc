"""Hypothesis strategies for random trees whose leaves follow a random schedule.

Every leaf reads its own slot k of the observation: a condition returns `flag[k]`, an action
returns `status[k]` and writes command field `c{k % N_FIELDS}` = k (and sometimes a blackboard
entry). Observation shapes are fixed (N_SLOTS slots), so one compiled program serves each tree.
"""

from __future__ import annotations

import itertools
from typing import Any

import gymnasium.spaces as spaces
import jax.numpy as jnp
import numpy as np
from hypothesis import strategies as st

import jaxbt as bt
from jaxbt import kinds

N_SLOTS = 64
N_FIELDS = 4
ENTRIES = (
    bt.Entry("e_float", (), jnp.float32, 0.0),
    bt.Entry("e_vec", (2,), jnp.int32, 0, forget_after=2),
    bt.Entry("e_flag", (), jnp.bool_, False, forget_after=3),
)


def command_template() -> dict[str, Any]:
    out = {f"c{i}": jnp.int32(-1) for i in range(N_FIELDS)}
    out["level"] = jnp.float32(0.0)
    return out


def example_obs() -> dict[str, Any]:
    return dict(flag=jnp.zeros(N_SLOTS, bool), status=jnp.ones(N_SLOTS, jnp.int32),
                value=jnp.zeros(N_SLOTS, jnp.float32))


def random_schedule(rng: np.random.Generator, ticks: int, worlds: int | None = None
                    ) -> dict[str, np.ndarray]:
    """Per tick (and world): each slot's condition flag, action status and a value in [0, 1]."""
    shape = (ticks, N_SLOTS) if worlds is None else (ticks, worlds, N_SLOTS)
    return dict(flag=rng.random(shape) < 0.5,
                status=rng.choice(np.array([1, 2, 3], np.int32), size=shape),
                value=rng.random(shape).astype(np.float32))


# ---------------------------------------------------------------- tree specs
# A spec is a nested tuple: (kind, *params, children...). Building numbers leaves and names.

LEAF_KINDS = ["cond", "action", "const_success", "const_running", "bb_cond", "known",
              "remember", "forget", "bb_action"]
PY_TREES_LEAF_KINDS = ["cond", "action", "const_success", "const_running"]
STATUS_MAPS = [bt.Inverter, bt.ForceSuccess, bt.ForceFailure, bt.RunningIsFailure,
               bt.RunningIsSuccess, bt.FailureIsSuccess, bt.FailureIsRunning,
               bt.SuccessIsFailure, bt.SuccessIsRunning]
PY_TREES_MAPS = [bt.Inverter, bt.RunningIsFailure, bt.RunningIsSuccess, bt.FailureIsSuccess,
                 bt.FailureIsRunning, bt.SuccessIsFailure, bt.SuccessIsRunning]


COMPOSITES = ["seq", "fb", "par", "map"]
EXTRA = ["repeat", "retry", "timeout", "guard", "sub", "lcontrol", "laction", "lmulti"]
# BT.CPP's kinds (jaxbt/kinds.py)
BTCPP = ["ifelse", "pmem", "seqmem", "runonce", "timelimit"]


@st.composite
def _spec(draw: Any, budget: int, leaves: list[str], inner: list[str], maps: list[type],
          any_threshold: bool) -> tuple:
    """A spec of about `budget` nodes (learning actions count their actions)."""
    if budget <= 1:
        return (draw(st.sampled_from(leaves)),)
    kind = draw(st.sampled_from(inner))

    def sub(b: int) -> tuple:
        return draw(_spec(b, leaves, inner, maps, any_threshold))

    def split(b: int) -> list[tuple]:
        n = draw(st.integers(1, max(1, min(5, b))))
        cuts = sorted(draw(st.lists(st.integers(0, b), min_size=n - 1, max_size=n - 1)))
        sizes = [hi - lo for lo, hi in zip([0] + cuts, cuts + [b], strict=True)]
        return [sub(max(1, size)) for size in sizes]

    rest = budget - 1
    if kind in ("seq", "fb"):
        return (kind, draw(st.booleans()), split(rest))
    if kind == "par":
        children = split(rest)
        m = draw(st.integers(1, len(children))) if any_threshold else None
        return ("par", m, children)
    if kind == "map":
        return ("map", draw(st.sampled_from(maps)), sub(rest))
    if kind in ("repeat", "retry", "timeout", "timelimit"):
        return (kind, draw(st.integers(1, 3)), sub(rest))
    if kind == "ifelse":
        n = draw(st.integers(2, 3))
        return ("ifelse", draw(st.booleans()), [sub(max(1, rest // n)) for _ in range(n)])
    if kind == "pmem":
        children = split(rest)
        n = len(children)
        wait_all = draw(st.booleans())
        succ = draw(st.sampled_from([-1] + list(range(1, n + 1))))
        fail = draw(st.sampled_from([-1] + list(range(1, n + 1))))
        return ("pmem", (succ, fail, wait_all), children)
    if kind == "seqmem":
        return ("seqmem", None, split(rest))
    if kind == "runonce":
        return ("runonce", sub(rest))
    if kind in ("guard", "sub"):
        return (kind, sub(rest))
    if kind == "lcontrol":
        return ("lcontrol", (draw(st.booleans()), draw(st.booleans())), split(rest))
    if kind == "laction":
        return ("laction", draw(st.integers(1, 4)), draw(st.booleans()))
    if kind == "lmulti":
        nvec = draw(st.lists(st.integers(1, 3), min_size=1, max_size=3))
        return ("lmulti", nvec, draw(st.booleans()))
    raise ValueError(kind)


def tree_specs(max_nodes: int = 40) -> st.SearchStrategy:
    """Specs of up to ~max_nodes nodes using every node kind."""
    return st.integers(1, max_nodes).flatmap(
        lambda b: _spec(b, LEAF_KINDS, COMPOSITES + EXTRA + BTCPP, STATUS_MAPS, True))


def py_trees_specs(max_nodes: int = 40) -> st.SearchStrategy:
    """Specs using only kinds py_trees shares with jaxbt (a Parallel needs all to succeed)."""
    return st.integers(1, max_nodes).flatmap(
        lambda b: _spec(b, PY_TREES_LEAF_KINDS, COMPOSITES, PY_TREES_MAPS, False))


class TreeBuilder:
    """Turns a spec into jaxbt nodes, numbering leaf slots and learning-node names."""

    def __init__(self) -> None:
        self.slots = itertools.count()
        self.names = itertools.count()

    def slot(self) -> int:
        k = next(self.slots)
        if k >= N_SLOTS:
            raise OverflowError("tree has more leaves than schedule slots")
        return k

    def condition(self) -> bt.Condition:
        k = self.slot()
        return bt.Condition(f"cond{k}", lambda o, b, k=k: o["flag"][k])

    def action(self, k: int | None = None) -> bt.Action:
        k = self.slot() if k is None else k
        field = f"c{k % N_FIELDS}"
        return bt.Action(f"act{k}", lambda o, b, k=k, f=field: bt.act(o["status"][k], **{f: k}))

    def build(self, spec: tuple) -> bt.Node:
        kind = spec[0]
        if kind == "cond":
            return self.condition()
        if kind == "action":
            return self.action()
        if kind == "const_success":
            k = self.slot()
            return bt.Action(f"ok{k}", lambda o, b, k=k: bt.act(bt.SUCCESS, c0=k, level=1.5))
        if kind == "const_running":
            k = self.slot()
            return bt.Action(f"run{k}", lambda o, b, k=k: bt.act(bt.RUNNING, c1=k))
        if kind == "bb_cond":
            k = self.slot()
            return bt.Condition(
                f"bb{k}", lambda o, b, k=k: (b["e_float"] > o["value"][k]) | b["e_flag.known"])
        if kind == "known":
            k = self.slot()
            return bt.IsKnown(("e_vec", "e_flag", "e_float")[k % 3])
        if kind == "remember":
            k = self.slot()
            if k % 2:
                return bt.Remember("e_float", lambda o, b, k=k: o["value"][k])
            return bt.Remember("e_vec", lambda o, b, k=k: jnp.stack(
                [o["status"][k], b["e_vec"][0] + 1]).astype(jnp.int32))
        if kind == "forget":
            k = self.slot()
            return bt.Forget(("e_vec", "e_flag", "e_float")[k % 3])
        if kind == "bb_action":
            k = self.slot()
            return bt.Action(f"bbact{k}", lambda o, b, k=k: bt.act(
                o["status"][k], bb={"e_flag": o["flag"][k]}, level=b["e_float"]))
        if kind == "seq":
            return bt.Sequence([self.build(c) for c in spec[2]], memory=spec[1])
        if kind == "fb":
            return bt.Fallback([self.build(c) for c in spec[2]], memory=spec[1])
        if kind == "par":
            return bt.Parallel([self.build(c) for c in spec[2]], threshold=spec[1])
        if kind == "map":
            return spec[1](self.build(spec[2]))
        if kind == "repeat":
            return bt.Repeat(self.build(spec[2]), spec[1])
        if kind == "retry":
            return bt.Retry(self.build(spec[2]), spec[1])
        if kind == "timeout":
            return bt.Timeout(self.build(spec[2]), spec[1])
        if kind == "timelimit":
            return kinds.TimeLimit(self.build(spec[2]), spec[1])
        if kind == "ifelse":
            return kinds.IfThenElse([self.build(c) for c in spec[2]], memory=spec[1])
        if kind == "pmem":
            succ, fail, wait_all = spec[1]
            return kinds.ParallelMemory([self.build(c) for c in spec[2]], succ, fail, wait_all)
        if kind == "seqmem":
            return kinds.SequenceWithMemory([self.build(c) for c in spec[2]])
        if kind == "runonce":
            return kinds.RunOnce(self.build(spec[1]))
        if kind == "guard":
            return bt.Guard(self.condition(), self.build(spec[1]))
        if kind == "sub":
            return bt.SubTree(f"sub{next(self.names)}", self.build(spec[1]))
        if kind == "lcontrol":
            children = [self.build(c) for c in spec[2]]
            masked, memory = spec[1]
            masks = [self.condition() if masked and j % 2 else None
                     for j in range(len(children))]
            return bt.LearningControl(f"L{next(self.names)}", children,
                                      self.observation(), masks if masked else None, memory)
        if kind == "laction":
            actions = [self.action() for _ in range(spec[1])]
            masks = [self.condition() for _ in actions] if spec[2] else None
            return bt.LearningAction(f"L{next(self.names)}", actions, self.observation(), masks)
        if kind == "lmulti":
            groups = [[self.action() for _ in range(n)] for n in spec[1]]
            masks = [[self.condition() if j else None for j in range(len(g))] for g in groups]
            return bt.LearningAction(f"L{next(self.names)}", groups, self.observation(),
                                     masks if spec[2] else None)
        raise ValueError(f"unknown spec kind {kind}")

    def observation(self) -> list[Any]:
        k = self.slot()
        box = spaces.Box(0.0, 1.0, shape=())
        return [self.condition(),
                bt.Feature(f"value{k}", lambda o, b, k=k: o["value"][k], box),
                bt.Feature(f"status{k}", lambda o, b, k=k: o["status"][k] - 1, spaces.Discrete(3))]


def btcpp_specs(max_nodes: int = 30) -> st.SearchStrategy:
    """Specs built mostly from BT.CPP's kinds (jaxbt/kinds.py) over scheduled leaves."""
    return st.integers(1, max_nodes).flatmap(
        lambda b: _spec(b, PY_TREES_LEAF_KINDS, ["seq", "fb", "map"] + BTCPP, STATUS_MAPS, True))


def py_trees_convertible_specs(max_nodes: int = 40) -> st.SearchStrategy:
    """Specs of the py_trees kinds jaxbt.from_py_trees converts (adds Repeat, Retry and
    PassThrough, written as SubTree, to py_trees_specs' kinds)."""
    return st.integers(1, max_nodes).flatmap(
        lambda b: _spec(b, PY_TREES_LEAF_KINDS, COMPOSITES + ["repeat", "retry", "sub"],
                        PY_TREES_MAPS, False))

"""Node kinds from BehaviorTree.CPP's standard library that the thesis's set cannot express.

Each reproduces the BT.CPP v4 node of the same name tick for tick (see jaxbt/xml.py's table).
Their compiled ticks live in jaxbt/_kinds_tick.py and are checked against the reference
interpreter like every other kind. Two keep state across halts, as BT.CPP does:
SequenceWithMemory's cursor and RunOnce's result.
"""

from __future__ import annotations

import dataclasses

from jaxbt.errors import NodeParameterError, ThresholdError
from jaxbt.nodes import Composite, Decorator, Node, _check_children, _check_count, _check_name
from jaxbt.nodes import _set as _set_field
from jaxbt.nodes import _where as _node_where

_node = dataclasses.dataclass(frozen=True, eq=False)

# ParallelMemory keeps "finished" and "succeeded" bits of each child in one int32 counter.
MAX_PARALLEL_CHILDREN = 15


@_node
class IfThenElse(Composite):
    """children = (condition, then[, else]). memory=True is BT.CPP's IfThenElse: the condition
    is ticked (resumed while RUNNING) until it succeeds or fails, then the chosen branch runs to
    completion without re-ticking the condition. memory=False is BT.CPP's WhileDoElse: the
    condition is re-ticked every tick and switching branch halts the other one. Without an
    else branch a failed condition returns FAILURE."""

    children: tuple[Node, ...]
    memory: bool = True
    name: str = "IfThenElse"

    def __post_init__(self) -> None:
        _check_name(self)
        children = _check_children(self, self.children)
        if len(children) not in (2, 3):
            raise NodeParameterError(
                _node_where(self), f"takes 2 or 3 children (condition, then[, else]), got "
                f"{len(children)}")
        _set_field(self, "children", children)

    def state_slots(self) -> tuple[str, ...]:
        return ("cursor",) if self.memory else ()


@_node
class ParallelMemory(Composite):
    """BT.CPP's Parallel (wait_all=False) and ParallelAll (wait_all=True): children that have
    finished are not ticked again until the node finishes. Parallel ticks the unfinished
    children left to right and stops as soon as `success_count` have succeeded (SUCCESS) or
    success became impossible or `failure_count` have failed (FAILURE); ParallelAll ticks every
    unfinished child and, once all have finished, fails when at least `failure_count` failed.
    Negative counts count from N: -1 is all children."""

    children: tuple[Node, ...]
    success_count: int = -1
    failure_count: int = 1
    wait_all: bool = False
    name: str = "ParallelMemory"

    def __post_init__(self) -> None:
        _check_name(self)
        children = _check_children(self, self.children)
        _set_field(self, "children", children)
        n = len(children)
        if n > MAX_PARALLEL_CHILDREN:
            raise NodeParameterError(
                _node_where(self), f"has {n} children; at most {MAX_PARALLEL_CHILDREN} are "
                "supported (nest them)")
        if self.wait_all:
            _set_field(self, "success_count", -1)  # ParallelAll waits for all: unused
        counts = ("failure_count",) if self.wait_all else ("success_count", "failure_count")
        for field in counts:
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ThresholdError(_node_where(self), f"{field} must be an int, got {value!r}")
            resolved = value if value >= 0 else n + value + 1
            if not 1 <= resolved <= n:
                raise ThresholdError(
                    _node_where(self), f"{field}={value} must resolve to 1..N={n} "
                    "(negative counts from N: -1 is all)")

    def _resolve(self, value: int) -> int:
        n = len(self.children)
        return value if value >= 0 else n + value + 1

    @property
    def success_threshold(self) -> int:
        """Successes needed (resolved: 1..N)."""
        return self._resolve(self.success_count)

    @property
    def failure_threshold(self) -> int:
        """Failures that fail the node (resolved: 1..N)."""
        return self._resolve(self.failure_count)

    def state_slots(self) -> tuple[str, ...]:
        return ("counter",)


@_node
class SequenceWithMemory(Composite):
    """BT.CPP's SequenceWithMemory: like Sequence(memory=True), but its cursor survives a
    failure (the next tick restarts at the child that failed) and halting; it is reset only
    when every child has succeeded. A child that succeeds on its first tick ends the tick
    (RUNNING) when children remain, one that succeeds after RUNNING hands on at once."""

    children: tuple[Node, ...]
    name: str = "SequenceWithMemory"

    def __post_init__(self) -> None:
        _check_name(self)
        _set_field(self, "children", _check_children(self, self.children))

    def state_slots(self) -> tuple[str, ...]:
        return ("cursor", "persistent")


@_node
class RunOnce(Decorator):
    """BT.CPP's RunOnce with then_skip=false: ticks its child until it finishes, then returns
    that status forever without ticking it again (kept across halts)."""

    child: Node
    name: str = "RunOnce"

    def state_slots(self) -> tuple[str, ...]:
        return ("persistent",)


@_node
class TimeLimit(Decorator):
    """BT.CPP's Timeout counted in ticks: ticks its child on at most `ticks` consecutive
    ticks; if it is still RUNNING after them, the next tick halts it and returns FAILURE
    without ticking it. (jaxbt's Timeout instead fails on the `ticks`-th tick itself.)"""

    child: Node
    ticks: int
    name: str = "TimeLimit"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_count(self, "ticks")

    def state_slots(self) -> tuple[str, ...]:
        return ("counter",)


KINDS: tuple[type[Node], ...] = (IfThenElse, ParallelMemory, SequenceWithMemory, RunOnce,
                                 TimeLimit)

"""Immutable node descriptions: the static structure of a behavior tree.

Building a tree runs no JAX. Nodes compare and hash by identity (they hold functions and spaces).
Every node exposes `children` (a tuple, empty for leaves), `kind` (its class name) and `name`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, NamedTuple

from jaxbt.errors import (
    DecoratorArityError,
    EmptyCompositeError,
    LearningNodeError,
    NodeParameterError,
    NotANodeError,
    ThresholdError,
)
from jaxbt.guards import check_structure
from jaxbt.status import FAILURE, RUNNING, SUCCESS

ConditionFn = Callable[[Mapping[str, Any], Mapping[str, Any]], Any]
ActionFn = Callable[[Mapping[str, Any], Mapping[str, Any]], "ActionResult"]

_node = dataclasses.dataclass(frozen=True, eq=False)


class ActionResult(NamedTuple):
    """What an action returns: its status, the command fields it writes, the entries it sets."""

    status: Any
    command: dict[str, Any] = {}
    blackboard: dict[str, Any] = {}


def act(status: int, bb: Mapping[str, Any] | None = None, **command_fields: Any) -> ActionResult:
    """Build an ActionResult: `act(RUNNING, forward=1)`; `bb` maps entry names to new values."""
    return ActionResult(status, dict(command_fields), dict(bb or {}))


class Node:
    """Base class of every node description."""

    name: str
    children: tuple[Node, ...]  # a field or property in each subclass

    @property
    def kind(self) -> str:
        return type(self).__name__


def _where(node: Any) -> str:
    name = getattr(node, "name", None)
    return f"{type(node).__name__}({name!r})" if isinstance(name, str) else type(node).__name__


def _set(node: Node, field: str, value: Any) -> None:
    object.__setattr__(node, field, value)


def _check_name(node: Node) -> None:
    if not isinstance(node.name, str):
        if isinstance(node.name, Node):
            raise DecoratorArityError(
                _where(node), "got a second node where its name was expected; decorators "
                "take exactly one child")
        raise NodeParameterError(
            _where(node), f"name must be a str, got {type(node.name).__name__}")


def _check_children(node: Node, children: Any) -> tuple[Node, ...]:
    if isinstance(children, Node):
        children = (children,)
    try:
        children = tuple(children)
    except TypeError:
        raise NotANodeError(
            _where(node), f"children must be a sequence of nodes, got {type(children).__name__}"
        ) from None
    if not children:
        raise EmptyCompositeError(_where(node), "a composite needs at least one child")
    for i, child in enumerate(children):
        if not isinstance(child, Node):
            raise NotANodeError(
                _where(node), f"child {i} is not a Node (got {type(child).__name__})")
    return children


def _check_child(node: Node, child: Any) -> None:
    if isinstance(child, (list, tuple)):
        raise DecoratorArityError(
            _where(node), f"a decorator takes exactly one child, got {len(child)}")
    if not isinstance(child, Node):
        raise NotANodeError(_where(node), f"child is not a Node (got {type(child).__name__})")


def _check_count(node: Node, field: str) -> None:
    value = getattr(node, field)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise NodeParameterError(_where(node), f"{field} must be an int >= 1, got {value!r}")


# ---------------------------------------------------------------- composites


class Composite(Node):
    """A node with an ordered list of children."""


@_node
class Sequence(Composite):
    """Ticks children left to right while they succeed (->). memory=True resumes at the running
    child instead of re-ticking from the first (reactive, the thesis's default)."""

    children: tuple[Node, ...]
    memory: bool = False
    name: str = "Sequence"

    def __post_init__(self) -> None:
        _check_name(self)
        _set(self, "children", _check_children(self, self.children))


@_node
class Fallback(Composite):
    """Ticks children left to right until one does not fail (?); memory as for Sequence."""

    children: tuple[Node, ...]
    memory: bool = False
    name: str = "Fallback"

    def __post_init__(self) -> None:
        _check_name(self)
        _set(self, "children", _check_children(self, self.children))


Selector = Fallback


@_node
class Parallel(Composite):
    """Ticks every child; SUCCESS when >= threshold succeed, FAILURE when more than N - threshold
    fail, else RUNNING (the thesis's Algorithm 3). threshold defaults to N (all)."""

    children: tuple[Node, ...]
    threshold: int | None = None
    name: str = "Parallel"

    def __post_init__(self) -> None:
        _check_name(self)
        children = _check_children(self, self.children)
        _set(self, "children", children)
        m = len(children) if self.threshold is None else self.threshold
        if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= len(children):
            raise ThresholdError(
                _where(self), f"threshold M={m!r} must be an int with 1 <= M <= N={len(children)}")
        _set(self, "threshold", m)


# ---------------------------------------------------------------- decorators


class Decorator(Node):
    """A node with exactly one child that changes when it is ticked or what it returns."""

    child: Node

    @property
    def children(self) -> tuple[Node, ...]:
        return (self.child,)

    def __post_init__(self) -> None:
        _check_child(self, self.child)
        _check_name(self)


class StatusMap(Decorator):
    """Ticks its child and maps the child's status through `table` (statuses not listed pass)."""

    table: ClassVar[dict[int, int]] = {}


@_node
class Inverter(StatusMap):
    """SUCCESS <-> FAILURE; RUNNING passes."""

    child: Node
    name: str = "Inverter"
    table: ClassVar[dict[int, int]] = {SUCCESS: FAILURE, FAILURE: SUCCESS}


@_node
class ForceSuccess(StatusMap):
    """SUCCESS unless the child is RUNNING."""

    child: Node
    name: str = "ForceSuccess"
    table: ClassVar[dict[int, int]] = {FAILURE: SUCCESS}


@_node
class ForceFailure(StatusMap):
    """FAILURE unless the child is RUNNING."""

    child: Node
    name: str = "ForceFailure"
    table: ClassVar[dict[int, int]] = {SUCCESS: FAILURE}


@_node
class RunningIsFailure(StatusMap):
    """RUNNING -> FAILURE."""

    child: Node
    name: str = "RunningIsFailure"
    table: ClassVar[dict[int, int]] = {RUNNING: FAILURE}


@_node
class RunningIsSuccess(StatusMap):
    """RUNNING -> SUCCESS."""

    child: Node
    name: str = "RunningIsSuccess"
    table: ClassVar[dict[int, int]] = {RUNNING: SUCCESS}


@_node
class FailureIsSuccess(StatusMap):
    """FAILURE -> SUCCESS."""

    child: Node
    name: str = "FailureIsSuccess"
    table: ClassVar[dict[int, int]] = {FAILURE: SUCCESS}


@_node
class FailureIsRunning(StatusMap):
    """FAILURE -> RUNNING."""

    child: Node
    name: str = "FailureIsRunning"
    table: ClassVar[dict[int, int]] = {FAILURE: RUNNING}


@_node
class SuccessIsFailure(StatusMap):
    """SUCCESS -> FAILURE."""

    child: Node
    name: str = "SuccessIsFailure"
    table: ClassVar[dict[int, int]] = {SUCCESS: FAILURE}


@_node
class SuccessIsRunning(StatusMap):
    """SUCCESS -> RUNNING."""

    child: Node
    name: str = "SuccessIsRunning"
    table: ClassVar[dict[int, int]] = {SUCCESS: RUNNING}


STATUS_MAPS: tuple[type[StatusMap], ...] = (
    Inverter, ForceSuccess, ForceFailure, RunningIsFailure, RunningIsSuccess,
    FailureIsSuccess, FailureIsRunning, SuccessIsFailure, SuccessIsRunning,
)


@_node
class Repeat(Decorator):
    """Ticks its child until it has succeeded n times (RUNNING in between); FAILURE if it fails."""

    child: Node
    n: int
    name: str = "Repeat"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_count(self, "n")


@_node
class Retry(Decorator):
    """Ticks its child until it succeeds; FAILURE once it has failed n times (RUNNING between)."""

    child: Node
    n: int
    name: str = "Retry"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_count(self, "n")


@_node
class Timeout(Decorator):
    """Ticks its child; FAILURE (and the child halted) if it is still RUNNING on its
    `ticks`-th consecutive tick."""

    child: Node
    ticks: int
    name: str = "Timeout"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_count(self, "ticks")


@_node
class Guard(Decorator):
    """Ticks `condition`, then its child only while the condition holds; FAILURE otherwise."""

    condition: Condition
    child: Node
    name: str = "Guard"

    @property
    def children(self) -> tuple[Node, ...]:
        return (self.condition, self.child)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.condition, Condition):
            raise NotANodeError(
                _where(self),
                f"condition must be a Condition, got {type(self.condition).__name__}")


@_node
class SubTree(Node):
    """A named, reusable sub-tree (write a Python function of its arguments returning one)."""

    name: str
    child: Node

    @property
    def children(self) -> tuple[Node, ...]:
        return (self.child,)

    def __post_init__(self) -> None:
        _check_name(self)
        _check_child(self, self.child)


# ---------------------------------------------------------------- leaves


class Leaf(Node):
    """A node without children: a condition or an action."""

    @property
    def children(self) -> tuple[Node, ...]:
        return ()


def _check_fn(node: Node) -> None:
    _check_name(node)
    if not callable(node.fn):
        raise NodeParameterError(_where(node), f"fn must be callable, got {type(node.fn).__name__}")


@_node
class Condition(Leaf):
    """fn(obs, bb) -> bool scalar; SUCCESS if true, FAILURE if false (never RUNNING)."""

    name: str
    fn: ConditionFn

    def __post_init__(self) -> None:
        _check_fn(self)


@_node
class Action(Leaf):
    """fn(obs, bb) -> ActionResult(status, command fields, blackboard entries); use `act`."""

    name: str
    fn: ActionFn

    def __post_init__(self) -> None:
        _check_fn(self)


class BlackboardNode(Leaf):
    """A leaf that reads or writes one declared blackboard entry."""

    entry: str

    def __post_init__(self) -> None:
        if not isinstance(self.entry, str):
            raise NodeParameterError(_where(self), "entry must be the entry's name (a str)")
        if self.name == "":
            _set(self, "name", self.default_name())
        _check_name(self)

    def default_name(self) -> str:
        raise NotImplementedError


@_node
class IsKnown(BlackboardNode):
    """Condition: the entry holds a value (set and not yet forgotten)."""

    entry: str
    name: str = ""

    def default_name(self) -> str:
        return f"know {self.entry}?"


@_node
class Remember(BlackboardNode):
    """Action: sets the entry to fn(obs, bb), marks it known, returns SUCCESS."""

    entry: str
    fn: ConditionFn
    name: str = ""

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_fn(self)

    def default_name(self) -> str:
        return f"remember {self.entry}"


@_node
class Forget(BlackboardNode):
    """Action: marks the entry unknown, returns SUCCESS."""

    entry: str
    name: str = ""

    def default_name(self) -> str:
        return f"forget {self.entry}"


# ---------------------------------------------------------------- learning nodes


@_node
class Feature:
    """One observation feature of a learning node: fn(obs, bb) -> array in a gymnasium space
    (Discrete(n): one-hot; Box: scaled to [-1, 1] where its bounds are finite)."""

    name: str
    fn: ConditionFn
    space: Any

    def __post_init__(self) -> None:
        _check_fn(self)


class LearningNode(Node):
    """A node whose choice (of action or child) is made by a policy inside the tick."""

    observation: tuple[Condition | Feature, ...]
    masks: tuple[Any, ...] | None

    def _check_observation(self) -> None:
        obs = self.observation
        if isinstance(obs, (Condition, Feature)):
            obs = (obs,)
        obs = tuple(obs)
        for i, f in enumerate(obs):
            if not isinstance(f, (Condition, Feature)):
                raise LearningNodeError(
                    _where(self),
                    f"observation[{i}] must be a Condition or Feature, got {type(f).__name__}")
        _set(self, "observation", obs)


def _check_masks(node: Node, masks: Any, n: int, where: str) -> tuple[Condition | None, ...]:
    masks = tuple(masks)
    if len(masks) != n:
        raise LearningNodeError(_where(node), f"{where}: {len(masks)} masks for {n} choices")
    for i, m in enumerate(masks):
        if m is not None and not isinstance(m, Condition):
            raise LearningNodeError(
                _where(node), f"{where}[{i}] must be a Condition or None, got {type(m).__name__}")
    return masks


@_node
class LearningAction(LearningNode):
    """A learning execution node: each tick its policy picks one of `actions` and ticks it.

    `actions` is a sequence of Action (Discrete) or of sequences of Action (MultiDiscrete: one
    action per group per tick, ticked left to right; SUCCESS if all succeed, FAILURE if any
    fails, else RUNNING). `masks` holds, per action (per group for MultiDiscrete), a Condition
    that must hold for that action to be chosen, or None. All actions masked -> FAILURE.
    """

    name: str
    actions: tuple[Any, ...]
    observation: tuple[Condition | Feature, ...] = ()
    masks: tuple[Any, ...] | None = None

    @property
    def multi(self) -> bool:
        """Whether the action space is MultiDiscrete (groups of actions)."""
        return isinstance(self.actions[0], tuple)

    @property
    def groups(self) -> tuple[tuple[Action, ...], ...]:
        """The action groups (one group for a Discrete node)."""
        return self.actions if self.multi else (self.actions,)

    @property
    def children(self) -> tuple[Node, ...]:
        return tuple(a for g in self.groups for a in g)

    def __post_init__(self) -> None:
        _check_name(self)
        actions = tuple(self.actions) if not isinstance(self.actions, Node) else (self.actions,)
        if not actions:
            raise EmptyCompositeError(_where(self), "a learning action needs at least one action")
        multi = not isinstance(actions[0], Node)
        groups = [tuple(g) for g in actions] if multi else [actions]
        for gi, group in enumerate(groups):
            if not group:
                raise EmptyCompositeError(_where(self), f"action group {gi} is empty")
            for i, a in enumerate(group):
                if not isinstance(a, Action):
                    raise NotANodeError(
                        _where(self), f"action {gi}.{i} must be an Action, got {type(a).__name__}")
        _set(self, "actions", tuple(groups) if multi else actions)
        self._check_observation()
        if self.masks is not None:
            if multi:
                masks = tuple(self.masks)
                if len(masks) != len(groups):
                    raise LearningNodeError(
                        _where(self), f"{len(masks)} mask groups for {len(groups)} action groups")
                masks = tuple(
                    _check_masks(self, m, len(g), f"masks[{gi}]")
                    for gi, (m, g) in enumerate(zip(masks, groups, strict=True)))
            else:
                masks = _check_masks(self, self.masks, len(actions), "masks")
            _set(self, "masks", masks)


@_node
class LearningControl(LearningNode):
    """A learning control-flow node: its children are its action space; each tick its policy
    picks one child, ticks it and returns that child's status (FAILURE if all are masked).

    `memory=True` runs a choice as an option (call and return): a child that returned RUNNING
    is ticked again at the next tick without asking the policy, until it returns SUCCESS or
    FAILURE, is masked, or the node is halted; the trace records the held child as the action.
    """

    name: str
    children: tuple[Node, ...]
    observation: tuple[Condition | Feature, ...] = ()
    masks: tuple[Condition | None, ...] | None = None
    memory: bool = False

    def __post_init__(self) -> None:
        _check_name(self)
        if not isinstance(self.memory, bool):
            raise NodeParameterError(_where(self), f"memory must be a bool, got {self.memory!r}")
        _set(self, "children", _check_children(self, self.children))
        self._check_observation()
        if self.masks is not None:
            _set(self, "masks", _check_masks(self, self.masks, len(self.children), "masks"))


def iter_nodes(root: Node) -> list[Node]:
    """All nodes of a tree in depth-first order (the order of a compiled tree's `nodes`)."""
    check_structure(root)
    out: list[Node] = []
    stack = [root]
    while stack:
        node = stack.pop()
        out.append(node)
        stack.extend(reversed(node.children))
    return out

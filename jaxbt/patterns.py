"""Builders for the design patterns of Colledanchise and Ögren (thesis Sections 2.1.6-2.1.8):
explicit success conditions, implicit sequences and PPA back-chaining.

Conditions are matched by name: two Condition objects with the same name state the same fact.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from collections.abc import Sequence as SequenceT

from jaxbt.errors import NodeParameterError, NotANodeError, TreeError
from jaxbt.nodes import Condition, Fallback, Node, Sequence


class UnreachableGoalError(TreeError):
    """Back-chaining found a condition that no action achieves (and that is not allowed to be
    left to the world)."""


class PlanCycleError(TreeError):
    """Back-chaining found a condition that (through preconditions) requires itself."""


def explicit_success(goal: Condition, steps: Node | SequenceT[Node], name: str = "") -> Fallback:
    """`?[ (goal?), ->[steps] ]`: the steps run only while the goal does not hold yet."""
    _need_condition(goal, "explicit_success(goal)")
    body = [steps] if isinstance(steps, Node) else list(steps)
    if not body:
        raise NodeParameterError("explicit_success(steps)", "needs at least one step")
    for i, s in enumerate(body):
        if not isinstance(s, Node):
            raise NotANodeError(f"explicit_success(steps[{i}])",
                                f"expected a Node, got {type(s).__name__}")
    action = body[0] if len(body) == 1 else Sequence(body)
    return Fallback([goal, action], name=name or "Fallback")


def implicit_sequence(steps: SequenceT[tuple[Node, Condition]], name: str = "") -> Fallback:
    """A sequence of steps made reactive: steps are (action, postcondition) in execution order.

    Builds `?[ (post_n?), ->[(post_{n-1}?), action_n], ..., ->[(post_1?), action_2], action_1 ]`:
    the goal first, then the latest step whose precondition (the previous step's
    postcondition) already holds."""
    steps = list(steps)
    if not steps:
        raise NodeParameterError("implicit_sequence(steps)", "needs at least one step")
    for i, step in enumerate(steps):
        if not (isinstance(step, tuple) and len(step) == 2):
            raise NodeParameterError(f"implicit_sequence(steps[{i}])",
                                     "each step must be an (action, postcondition) pair")
        if not isinstance(step[0], Node):
            raise NotANodeError(f"implicit_sequence(steps[{i}])",
                                f"action must be a Node, got {type(step[0]).__name__}")
        _need_condition(step[1], f"implicit_sequence(steps[{i}]) postcondition")
    children: list[Node] = [steps[-1][1]]
    for k in range(len(steps) - 1, 0, -1):
        children.append(Sequence([steps[k - 1][1], steps[k][0]]))
    children.append(steps[0][0])
    return Fallback(children, name=name or "Fallback")


@dataclasses.dataclass(frozen=True, eq=False)
class ActionTemplate:
    """An action with the conditions it needs (preconditions) and achieves (postconditions)."""

    action: Node
    preconditions: tuple[Condition, ...] = ()
    postconditions: tuple[Condition, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.action, Node):
            raise NotANodeError("ActionTemplate(action)",
                                f"expected a Node, got {type(self.action).__name__}")
        where = f"ActionTemplate({self.action.name!r})"
        for field in ("preconditions", "postconditions"):
            value = getattr(self, field)
            value = (value,) if isinstance(value, Condition) else tuple(value)
            for i, c in enumerate(value):
                _need_condition(c, f"{where}.{field}[{i}]")
            object.__setattr__(self, field, value)
        if not self.postconditions:
            raise NodeParameterError(where, "needs at least one postcondition to be chained")


def back_chain(goal: Condition | SequenceT[Condition], templates: SequenceT[ActionTemplate],
               given: Iterable[str] = (), name: str = "") -> Node:
    """The PPA tree for a goal: each condition becomes `?[ (c?), ->[pre-trees..., action], ...]`
    with one branch per action achieving c, preconditions expanded the same way, recursively.

    `given` names conditions no action achieves that may stay plain conditions (facts left to
    the world); any other unachieved condition raises UnreachableGoalError, and a condition that
    requires itself raises PlanCycleError. A list of goals gives a Sequence of their trees."""
    templates = list(templates)
    for i, t in enumerate(templates):
        if not isinstance(t, ActionTemplate):
            raise NodeParameterError(f"back_chain(templates[{i}])",
                                     f"expected an ActionTemplate, got {type(t).__name__}")
    allowed = set(given)
    achievers: dict[str, list[ActionTemplate]] = {}
    for t in templates:
        for c in t.postconditions:
            achievers.setdefault(c.name, []).append(t)

    def expand(cond: Condition, chain: tuple[str, ...], seen: frozenset[str]) -> Node:
        trail = " -> ".join([*chain, cond.name])
        if cond.name in seen:
            raise PlanCycleError(f"back_chain({trail})",
                                 f"condition {cond.name!r} requires itself")
        options = achievers.get(cond.name, [])
        if not options:
            if cond.name in allowed:
                return cond
            raise UnreachableGoalError(
                f"back_chain({trail})",
                f"no action achieves {cond.name!r} (actions achieve: "
                f"{sorted(achievers)}; pass given=[{cond.name!r}] if the world provides it)")
        branches: list[Node] = []
        for t in options:
            pre = [expand(p, (*chain, cond.name, t.action.name), seen | {cond.name})
                   for p in t.preconditions]
            branches.append(Sequence([*pre, t.action]) if pre else t.action)
        return Fallback([cond, *branches])

    goals = [goal] if isinstance(goal, Condition) else list(goal)
    if not goals:
        raise NodeParameterError("back_chain(goal)", "needs at least one goal condition")
    for i, g in enumerate(goals):
        _need_condition(g, f"back_chain(goal[{i}])")
    trees = [expand(g, (), frozenset()) for g in goals]
    if len(trees) == 1:
        return trees[0] if not name else Sequence(trees, name=name)
    return Sequence(trees, name=name or "goals")


def _need_condition(c: object, where: str) -> None:
    if not isinstance(c, Condition):
        raise NotANodeError(where, f"expected a Condition, got {type(c).__name__}")

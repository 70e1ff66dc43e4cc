"""Compile-time checks of leaf functions, traced abstractly (jax.eval_shape) on the example
observation so bad trees fail with the node's path instead of deep inside XLA."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium.spaces as spaces
import jax
import numpy as np

from jaxbt.blackboard import BlackboardView, Entry
from jaxbt.errors import (
    ActionOutputError,
    BlackboardValueError,
    CommandFieldError,
    ConditionOutputError,
    LeafFunctionError,
    LearningNodeError,
    TreeError,
    UnknownEntryError,
)
from jaxbt.guards import constant_status, status_error
from jaxbt.nodes import ActionResult, Condition, Feature


class LeafContext:
    """Abstract example inputs for tracing leaves: observation, blackboard and command specs."""

    def __init__(self, obs: Any, entries: tuple[Entry, ...], command: Mapping[str, Any]) -> None:
        self.obs = jax.tree.map(_spec, obs)
        self.entries = {e.name: e for e in entries}
        self.values = {e.name: jax.ShapeDtypeStruct(e.shape, e.dtype) for e in entries}
        self.known = {e.name: jax.ShapeDtypeStruct((), np.bool_) for e in entries}
        self.command = {k: _spec(v) for k, v in command.items()}
        self.cache: dict[str, Any] = {}
        self.constant_status: dict[str, int] = {}  # actions whose status is a constant

    def _record(self, path: str, out: Any) -> Any:
        """Note an action's constant status (eval_shape's outputs lose the value)."""
        if isinstance(out, ActionResult):
            status = constant_status(out.status)
            if status is not None:
                self.constant_status[path] = status
        return out

    def prefetch(self, leaves: list[tuple[str, Callable]]) -> None:
        """Trace many leaves in one eval_shape (much faster than one each for big trees).
        If any leaf fails, nothing is cached and `trace` finds the culprit leaf by leaf."""
        def run(obs, values, known):
            return [self._record(path, fn(obs, BlackboardView(values, known, path)))
                    for path, fn in leaves]
        try:
            outs = jax.eval_shape(run, self.obs, self.values, self.known)
        except Exception:  # attributed to its leaf by `trace`
            return
        self.cache = {path: out for (path, _), out in zip(leaves, outs, strict=True)}

    def trace(self, path: str, fn: Callable, what: str) -> Any:
        """eval_shape fn(obs, bb), turning any failure into an error naming `path`."""
        if path in self.cache:
            return self.cache[path]

        def run(obs, values, known):
            return self._record(path, fn(obs, BlackboardView(values, known, path)))
        try:
            return jax.eval_shape(run, self.obs, self.values, self.known)
        except TreeError:
            raise
        except Exception as err:
            raise LeafFunctionError(
                path, f"{what} function failed on the example observation: "
                f"{type(err).__name__}: {err}") from err

    def entry(self, path: str, name: str) -> Entry:
        if name not in self.entries:
            raise UnknownEntryError(
                path, f"uses blackboard entry {name!r}, which is not declared "
                f"(declared: {sorted(self.entries)})")
        return self.entries[name]


def _spec(x: Any) -> jax.ShapeDtypeStruct:
    if isinstance(x, jax.ShapeDtypeStruct):
        return x
    arr = np.asarray(x) if not hasattr(x, "dtype") else x
    return jax.ShapeDtypeStruct(np.shape(arr), arr.dtype)


def _fits(value: jax.ShapeDtypeStruct, target: jax.ShapeDtypeStruct) -> bool:
    """Whether `value` may be written into a slot of type `target` without changing meaning."""
    if tuple(value.shape) != tuple(target.shape):
        return False
    if value.dtype == target.dtype:
        return True
    if not getattr(value, "weak_type", False):
        return False
    vk, tk = np.dtype(value.dtype).kind, np.dtype(target.dtype).kind
    return (vk, tk) in {("i", "i"), ("i", "u"), ("i", "f"), ("f", "f"), ("b", "b")}


def _describe(s: Any) -> str:
    if isinstance(s, jax.ShapeDtypeStruct):
        return f"{np.dtype(s.dtype).name}{list(s.shape)}"
    return type(s).__name__


def check_condition(ctx: LeafContext, path: str, node: Condition) -> None:
    out = ctx.trace(path, node.fn, "condition")
    if not (isinstance(out, jax.ShapeDtypeStruct) and out.shape == ()
            and np.dtype(out.dtype) == np.bool_):
        raise ConditionOutputError(
            path, f"a condition must return a boolean scalar, got {_describe(out)}")


def check_writes(ctx: LeafContext, path: str, result: ActionResult) -> None:
    """Check an action's abstract result: command fields and blackboard entries it writes."""
    for field, value in result.command.items():
        if field not in ctx.command:
            raise CommandFieldError(
                path, f"writes command field {field!r}, which does not exist "
                f"(fields: {sorted(ctx.command)})")
        if not _fits(value, ctx.command[field]):
            raise CommandFieldError(
                path, f"writes command field {field!r} as {_describe(value)}, "
                f"expected {_describe(ctx.command[field])}")
    for name, value in result.blackboard.items():
        entry = ctx.entry(path, name)
        if not _fits(value, jax.ShapeDtypeStruct(entry.shape, entry.dtype)):
            raise BlackboardValueError(
                path, f"writes blackboard entry {name!r} as {_describe(value)}, expected "
                f"{entry.dtype.name}{list(entry.shape)}")


def check_action(ctx: LeafContext, path: str, fn: Callable) -> None:
    out = ctx.trace(path, fn, "action")
    if not isinstance(out, ActionResult):
        raise ActionOutputError(
            path, f"an action must return an ActionResult (use act(...)), got {type(out).__name__}")
    status = out.status
    if not (isinstance(status, jax.ShapeDtypeStruct) and status.shape == ()
            and np.dtype(status.dtype).kind in "iu"):
        raise ActionOutputError(
            path, f"an action's status must be an integer scalar, got {_describe(status)}")
    if path in ctx.constant_status:
        why = status_error(ctx.constant_status[path])
        if why is not None:
            raise ActionOutputError(path, why)
    if not isinstance(out.command, dict) or not isinstance(out.blackboard, dict):
        raise ActionOutputError(path, "an action's command and blackboard must be dicts")
    check_writes(ctx, path, out)


def check_remember(ctx: LeafContext, path: str, entry_name: str, fn: Callable) -> None:
    entry = ctx.entry(path, entry_name)
    out = ctx.trace(path, fn, "remember")
    if not (isinstance(out, jax.ShapeDtypeStruct)
            and _fits(out, jax.ShapeDtypeStruct(entry.shape, entry.dtype))):
        raise BlackboardValueError(
            path, f"sets entry {entry_name!r} to {_describe(out)}, expected "
            f"{entry.dtype.name}{list(entry.shape)}")


def check_feature(ctx: LeafContext, path: str, feature: Condition | Feature) -> None:
    if isinstance(feature, Condition):
        check_condition(ctx, path, feature)
        return
    out = ctx.trace(path, feature.fn, "feature")
    space = feature.space
    if not isinstance(out, jax.ShapeDtypeStruct):
        raise LearningNodeError(path, f"a feature must return an array, got {_describe(out)}")
    if isinstance(space, spaces.Discrete):
        if out.shape != () or np.dtype(out.dtype).kind not in "iub":
            raise LearningNodeError(
                path, f"a Discrete feature must return an integer scalar, got {_describe(out)}")
    elif isinstance(space, spaces.Box):
        if tuple(out.shape) != tuple(space.shape):
            raise LearningNodeError(
                path, f"a Box{list(space.shape)} feature returned {_describe(out)}")
    else:
        raise LearningNodeError(
            path, f"feature space must be gymnasium Discrete or Box, got {type(space).__name__}")

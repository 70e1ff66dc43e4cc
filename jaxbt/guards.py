"""Guards against bad input to the compiler and the tick, each naming the node's path.

- Tree shape: `check_structure` walks a tree without recursion and refuses a node that contains
  itself (a cycle) or a tree deeper than `MAX_DEPTH` (the compiler, the reference interpreter
  and the renderers recurse once per level, so a deeper tree would end in a RecursionError).
- Statuses: an action's status must be SUCCESS, FAILURE or RUNNING. A constant outside them is
  refused when the tree is compiled; a traced one ticks as FAILURE and is flagged in
  `Trace.invalid`, as is a learning node's policy choosing an action outside its space.
- Parameters: `params_for` finds a learning node's entry in the tick's `params`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxbt.errors import CyclicTreeError, LearningNodeError, TreeDepthError
from jaxbt.status import FAILURE, RUNNING, SUCCESS

MAX_DEPTH = 128
"""Deepest tree compiled: the root is at depth 0, its children at depth 1, ..."""

VALID_STATUSES = (int(SUCCESS), int(FAILURE), int(RUNNING))


def short_path(path: str, keep: int = 4) -> str:
    """A long path with its middle elided: 'root/0:a/1:b/…(590 more)…/0:y/1:z'."""
    parts = path.split("/")
    if len(parts) <= 2 * keep + 1:
        return path
    hidden = len(parts) - 2 * keep
    return "/".join(parts[:keep] + [f"…({hidden} more)…"] + parts[-keep:])


def check_structure(root: Any, max_depth: int = MAX_DEPTH) -> None:
    """Refuse a tree in which a node contains itself, or deeper than `max_depth` (TreeError
    subclasses naming the path). A node may appear more than once side by side (shared)."""
    on_path: list[int] = []  # ids of the current node's ancestors, root first
    stack: list[tuple[Any, str, int] | None] = [(root, "root", 0)]
    while stack:
        item = stack.pop()
        if item is None:  # every child of the node on top of the path is done
            on_path.pop()
            continue
        node, path, depth = item
        if id(node) in on_path:
            raise CyclicTreeError(
                short_path(path), f"the node {getattr(node, 'name', node)!r} contains itself "
                "(a tree cannot hold a node inside its own sub-tree)")
        if depth > max_depth:
            raise TreeDepthError(
                short_path(path), f"the tree is deeper than {max_depth} levels "
                f"(jaxbt.guards.MAX_DEPTH); flatten long chains into one composite")
        kids = tuple(getattr(node, "children", ()))
        on_path.append(id(node))
        stack.append(None)
        for i in range(len(kids) - 1, -1, -1):
            child = kids[i]
            stack.append((child, f"{path}/{i}:{getattr(child, 'name', '?')}", depth + 1))


def constant_status(status: Any) -> int | None:
    """The status as a Python int when it is known without tracing, else None."""
    if isinstance(status, (bool, np.bool_)):
        return None  # refused as non-integer by the action checks
    if isinstance(status, (int, np.integer)):
        return int(status)
    if isinstance(status, np.ndarray) and status.shape == () and status.dtype.kind in "iu":
        return int(status)
    if isinstance(status, jax.Array) and not isinstance(status, jax.core.Tracer):
        try:
            return int(status)
        except (TypeError, ValueError):
            return None
    return None


def status_error(status: int) -> str | None:
    """Why a constant action status cannot be used, or None when it is valid."""
    if status in VALID_STATUSES:
        return None
    return (f"returns status {status}, which is not SUCCESS ({int(SUCCESS)}), "
            f"FAILURE ({int(FAILURE)}) or RUNNING ({int(RUNNING)})")


def invalid_status(status: Any) -> Any:
    """Whether an action's status lies outside SUCCESS / FAILURE / RUNNING (a Python bool for
    constants, a traced bool otherwise)."""
    c = constant_status(status)
    if c is not None:
        return c not in VALID_STATUSES
    s = jnp.asarray(status)
    return (s != SUCCESS) & (s != FAILURE) & (s != RUNNING)


def params_for(params: Any, name: str, path: str, needs_entry: bool) -> Any:
    """The tick's parameters for learning node `name`: `params[name]`. `params` is None (no
    parameters: every policy gets None) or a mapping by node name; a mapping without the
    node's entry is refused where the node's policy was supplied (`needs_entry`), and a
    default (uniform) policy then gets None."""
    if params is None:
        return None
    if not isinstance(params, Mapping):
        raise LearningNodeError(
            path, "params must be None or a mapping from learning node names to their "
            f"parameters, got {type(params).__name__}")
    if name in params:
        return params[name]
    if needs_entry:
        raise LearningNodeError(
            path, f"params has no entry {name!r} for this node's policy "
            f"(entries: {sorted(map(str, params))})")
    return None


def call_policy(policy: Any, params: Any, obs: Any, mask: Any, key: Any, name: str,
                path: str) -> Any:
    """policy(params, obs, mask, key), turning a failure (e.g. parameters of the wrong
    structure) into a LearningNodeError naming the node."""
    try:
        return policy(params, obs, mask, key)
    except LearningNodeError:
        raise
    except Exception as err:
        raise LearningNodeError(
            path, f"policy failed on params[{name!r}] ({type(params).__name__}): "
            f"{type(err).__name__}: {err}") from err

"""Seeing a tree: text (unicode or ascii) and Graphviz pictures, optionally coloured by a trace.

Symbols follow the thesis (Table 1): → Sequence, ? Fallback, ≡ Parallel, ◇ decorator,
(name) condition, * learning node, {name} sub-tree. Memory composites carry a superscript ᴹ
(ascii: M). Status marks from a trace: ✓ SUCCESS, ✗ FAILURE, … RUNNING, · not ticked.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from collections.abc import Sequence as SequenceT
from typing import Any

import numpy as np

from jaxbt.guards import check_structure
from jaxbt.nodes import (
    Action,
    BlackboardNode,
    Condition,
    Decorator,
    Fallback,
    Guard,
    IsKnown,
    LearningAction,
    LearningControl,
    LearningNode,
    Node,
    Parallel,
    Repeat,
    Retry,
    Sequence,
    SubTree,
    Timeout,
)
from jaxbt.status import FAILURE, INVALID, RUNNING, SUCCESS


class DotNotFoundError(FileNotFoundError):
    """The Graphviz program `dot`, needed for PNG/SVG pictures, is not installed."""


class TraceShapeError(ValueError):
    """A trace (or status array) does not match the tree it is drawn on."""


@dataclasses.dataclass(frozen=True)
class Row:
    """One node in depth-first order: its index, path, depth, description and parent index."""

    index: int
    path: str
    depth: int
    node: Node
    parent: int
    last: bool  # the last child of its parent (for drawing tree lines)


def rows(tree: Any) -> list[Row]:
    """The nodes of a tree (a Node or a compiled tree) depth-first, the order of `trace` arrays."""
    root = _root(tree)
    check_structure(root)
    out: list[Row] = []

    def visit(node: Node, path: str, depth: int, parent: int, last: bool) -> None:
        index = len(out)
        out.append(Row(index, path, depth, node, parent, last))
        kids = node.children
        for i, child in enumerate(kids):
            visit(child, f"{path}/{i}:{child.name}", depth + 1, index, i == len(kids) - 1)

    visit(root, "root", 0, -1, True)
    return out


def _root(tree: Any) -> Node:
    if isinstance(tree, Node):
        return tree
    for attr in ("root", "tree"):
        node = getattr(tree, attr, None)
        if isinstance(node, Node):
            return node
    nodes = getattr(tree, "nodes", None)
    if nodes:
        first = nodes[0]
        node = getattr(first, "node", first)
        if isinstance(node, Node):
            return node
    raise TypeError(f"expected a Node or a compiled tree, got {type(tree).__name__}")


# ---------------------------------------------------------------- labels

_SYMBOLS = {
    "unicode": {"Sequence": "→", "Fallback": "?", "Parallel": "≡", "Decorator": "◇",
                "memory": "ᴹ", "learning": "*"},
    "ascii": {"Sequence": "->", "Fallback": "?", "Parallel": "=", "Decorator": "<>",
              "memory": "M", "learning": "*"},
}
_MARKS = {
    "unicode": {SUCCESS: "✓", FAILURE: "✗", RUNNING: "…", INVALID: "·"},
    "ascii": {SUCCESS: "S", FAILURE: "F", RUNNING: "R", INVALID: "-"},
}
_BRANCH = {
    "unicode": ("├── ", "└── ", "│   ", "    "),
    "ascii": ("|-- ", "`-- ", "|   ", "    "),
}


def label(node: Node, charset: str = "unicode") -> str:
    """A node's one-line label in the thesis's notation, e.g. '→ Sequence', '(enemy close?)'."""
    sym = _SYMBOLS[_check_charset(charset)]
    named = node.name != node.kind
    if isinstance(node, (Sequence, Fallback)):
        head = sym[node.kind if isinstance(node, Sequence) else "Fallback"]
        head += sym["memory"] if node.memory else ""
        return f"{head} {node.name}" if named else head
    if isinstance(node, Parallel):
        head = f"{sym['Parallel']}{node.threshold}/{len(node.children)}"
        return f"{head} {node.name}" if named else head
    if isinstance(node, LearningNode):
        return f"{sym['learning']}{node.name}"
    if isinstance(node, SubTree):
        return "{" + node.name + "}"
    if isinstance(node, Decorator):
        params = _decorator_params(node)
        text = f"{sym['Decorator']} {node.kind}{params}"
        return f"{text} {node.name}" if named else text
    if isinstance(node, (Condition, IsKnown)):
        return f"({node.name})"
    return node.name


def _decorator_params(node: Decorator) -> str:
    if isinstance(node, (Repeat, Retry)):
        return f"({node.n})"
    if isinstance(node, Timeout):
        return f"({node.ticks} ticks)"
    return ""


def _check_charset(charset: str) -> str:
    if charset not in _SYMBOLS:
        raise ValueError(f"charset must be 'unicode' or 'ascii', got {charset!r}")
    return charset


# ---------------------------------------------------------------- traces


def statuses(tree: Any, trace: Any, world: int | tuple[int, ...] = 0) -> np.ndarray:
    """One world's per-node statuses (int, INVALID where not ticked) from a trace, a batched
    trace (leading axes indexed by `world`) or a status array of shape (..., n_nodes)."""
    n = len(rows(tree))
    status = np.asarray(getattr(trace, "status", trace))
    if status.ndim == 0 or status.shape[-1] != n:
        raise TraceShapeError(
            f"trace has per-node shape {status.shape} but the tree has {n} nodes")
    lead = status.ndim - 1
    index = (world,) if isinstance(world, (int, np.integer)) else tuple(world)
    if lead == 0:
        return status.astype(int)
    if len(index) > lead:
        raise TraceShapeError(f"world index {world!r} has more axes than the trace's {lead}")
    one = status[index]
    while one.ndim > 1:
        one = one[0]
    return one.astype(int)


# ---------------------------------------------------------------- text


def text(tree: Any, trace: Any = None, world: int | tuple[int, ...] = 0,
         charset: str = "unicode") -> str:
    """The tree as indented text, py_trees style; with a trace, each node's status mark."""
    charset = _check_charset(charset)
    tee, elbow, pipe, blank = _BRANCH[charset]
    marks = _MARKS[charset]
    all_rows = rows(tree)
    status = None if trace is None else statuses(tree, trace, world)
    lines = []
    prefixes: dict[int, str] = {-1: ""}
    for row in all_rows:
        if row.parent < 0:
            lead, own = "", ""
        else:
            lead = prefixes[row.parent]
            own = elbow if row.last else tee
        prefixes[row.index] = lead + ("" if row.parent < 0 else (blank if row.last else pipe))
        line = lead + own + label(row.node, charset)
        if status is not None:
            line += f"  {marks[int(status[row.index])]}"
        lines.append(line)
    return "\n".join(lines)


def summary(tree: Any, trace: Any, charset: str = "unicode") -> str:
    """A table over every world (and tick) of a batched trace: per node, the fraction of
    world-ticks in which it was ticked, and among those the fraction of each status."""
    table = summary_rows(tree, trace)
    labels = text(tree, charset=charset).split("\n")
    width = max(len(s) for s in labels)
    head = f"{'node':<{width}}  ticked  success  failure  running"
    lines = [head, "-" * len(head)]
    for lab, r in zip(labels, table, strict=True):
        lines.append(f"{lab:<{width}}  {r['ticked']:6.3f}  {r['success']:7.3f}  "
                     f"{r['failure']:7.3f}  {r['running']:7.3f}")
    return "\n".join(lines)


def summary_rows(tree: Any, trace: Any) -> list[dict[str, Any]]:
    """Per node: path, ticked fraction, and SUCCESS/FAILURE/RUNNING fractions among its ticks."""
    all_rows = rows(tree)
    status = np.asarray(getattr(trace, "status", trace))
    if status.shape[-1:] != (len(all_rows),):
        raise TraceShapeError(
            f"trace has per-node shape {status.shape} but the tree has {len(all_rows)} nodes")
    flat = status.reshape(-1, len(all_rows))
    ticked = flat != INVALID
    n_ticked = ticked.sum(axis=0)
    out = []
    for row in all_rows:
        k = row.index
        denom = max(int(n_ticked[k]), 1)
        out.append({
            "path": row.path,
            "ticked": float(n_ticked[k]) / max(flat.shape[0], 1),
            "success": float((flat[:, k] == SUCCESS).sum()) / denom,
            "failure": float((flat[:, k] == FAILURE).sum()) / denom,
            "running": float((flat[:, k] == RUNNING).sum()) / denom,
        })
    return out


# ---------------------------------------------------------------- graphviz

_FILL = {SUCCESS: "#8fd18f", FAILURE: "#f28b82", RUNNING: "#ffe066", INVALID: "#d9d9d9"}


def _shape(node: Node) -> dict[str, str]:
    if isinstance(node, LearningControl):
        return {"shape": "box", "peripheries": "2"}
    if isinstance(node, LearningAction):
        return {"shape": "box", "style": "rounded", "peripheries": "2"}
    if isinstance(node, (Sequence, Fallback, Parallel)):
        return {"shape": "box"}
    if isinstance(node, SubTree):
        return {"shape": "folder"}
    if isinstance(node, (Decorator, Guard)):
        return {"shape": "diamond"}
    if isinstance(node, (Condition, IsKnown)):
        return {"shape": "ellipse"}
    if isinstance(node, BlackboardNode):
        return {"shape": "note"}
    if isinstance(node, Action):
        return {"shape": "box", "style": "rounded"}
    return {"shape": "box"}


def _quote(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def dot(tree: Any, trace: Any = None, world: int | tuple[int, ...] = 0, title: str = "") -> str:
    """Graphviz dot text: one shape per node kind, filled by status when a trace is given
    (green SUCCESS, red FAILURE, yellow RUNNING, grey not ticked)."""
    all_rows = rows(tree)
    status = None if trace is None else statuses(tree, trace, world)
    lines = ["digraph tree {", '  graph [ordering="out", rankdir="TB", fontname="Helvetica"];',
             '  node [fontname="Helvetica", fontsize="11"];']
    if title:
        lines.append(f"  labelloc=t; label={_quote(title)};")
    for row in all_rows:
        attrs = _shape(row.node)
        text_label = label(row.node, "unicode")
        if isinstance(row.node, (Condition, IsKnown)):
            text_label = text_label[1:-1]  # the ellipse already says "condition"
        attrs["label"] = text_label
        attrs["tooltip"] = row.path
        if status is not None:
            attrs["style"] = ",".join(filter(None, [attrs.get("style", ""), "filled"]))
            attrs["fillcolor"] = _FILL[int(status[row.index])]
        body = ", ".join(f"{k}={_quote(v)}" for k, v in attrs.items())
        lines.append(f"  n{row.index} [{body}];")
    for row in all_rows:
        if row.parent >= 0:
            lines.append(f"  n{row.parent} -> n{row.index};")
    lines.append("}")
    return "\n".join(lines) + "\n"


def has_dot() -> bool:
    """Whether the Graphviz `dot` program is on PATH."""
    return shutil.which("dot") is not None


def render(tree: Any, trace: Any = None, world: int | tuple[int, ...] = 0,
           fmt: str = "png", title: str = "") -> bytes:
    """The picture as PNG or SVG bytes, drawn by Graphviz's `dot` program, or by matplotlib
    (jaxbt/draw.py) where `dot` is not installed."""
    if fmt not in ("png", "svg"):
        raise ValueError(f"fmt must be 'png' or 'svg', got {fmt!r}")
    program = shutil.which("dot")
    if program is None:
        from jaxbt import draw

        return draw.render(tree, trace, world, fmt, title)
    source = dot(tree, trace, world, title)
    done = subprocess.run([program, f"-T{fmt}"], input=source.encode(), capture_output=True,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"dot failed: {done.stderr.decode(errors='replace').strip()}")
    return done.stdout


@dataclasses.dataclass(frozen=True)
class Picture:
    """What `show` returns: a PNG in notebooks when `dot` is installed, the text otherwise."""

    text: str
    png: bytes | None

    def _repr_png_(self) -> bytes | None:
        return self.png

    def __repr__(self) -> str:
        return self.text


def show(tree: Any, trace: Any = None, world: int | tuple[int, ...] = 0,
         title: str = "") -> Picture:
    """A picture for notebooks: the coloured PNG (Graphviz's, else matplotlib's) and the text."""
    png = render(tree, trace, world, "png", title)
    return Picture(text(tree, trace, world), png)


def leaf_names(tree: Any) -> SequenceT[str]:
    """The names of a tree's leaves in depth-first order (handy in tests and tables)."""
    return [r.node.name for r in rows(tree) if not r.node.children]

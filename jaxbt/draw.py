"""Tree pictures drawn with matplotlib, for machines without Graphviz's `dot`.

The layout is the usual tidy one: leaves side by side in depth-first order, each parent centred
over its children, one row per depth; nodes are boxes (ellipses for conditions) filled by
status as in display.dot.
"""

from __future__ import annotations

import io
from typing import Any

from jaxbt.display import _FILL, label, rows, statuses
from jaxbt.nodes import Condition, IsKnown


def positions(tree: Any) -> list[tuple[float, int]]:
    """(x, depth) of every node in depth-first order: leaves at 0, 1, 2, ..., parents centred."""
    all_rows = rows(tree)
    kids: dict[int, list[int]] = {r.index: [] for r in all_rows}
    for r in all_rows:
        if r.parent >= 0:
            kids[r.parent].append(r.index)
    x: dict[int, float] = {}
    next_leaf = [0.0]

    def place(i: int) -> float:
        if not kids[i]:
            x[i] = next_leaf[0]
            next_leaf[0] += 1.0
        else:
            xs = [place(k) for k in kids[i]]
            x[i] = (xs[0] + xs[-1]) / 2
        return x[i]

    place(0)
    return [(x[r.index], r.depth) for r in all_rows]


def render(tree: Any, trace: Any = None, world: int | tuple[int, ...] = 0, fmt: str = "png",
           title: str = "") -> bytes:
    """PNG or SVG bytes of the tree, coloured by status when a trace is given."""
    from matplotlib.figure import Figure

    if fmt not in ("png", "svg"):
        raise ValueError(f"fmt must be 'png' or 'svg', got {fmt!r}")
    all_rows = rows(tree)
    status = None if trace is None else statuses(tree, trace, world)
    pos = positions(tree)
    width = max(p[0] for p in pos) + 1
    depth = max(p[1] for p in pos) + 1
    fig = Figure(figsize=(min(2.0 + 1.6 * width, 60.0), min(1.0 + 1.0 * depth, 40.0)))
    ax = fig.add_axes((0.0, 0.0, 1.0, 0.92 if title else 1.0))
    ax.set_xlim(-0.7, width - 0.3)
    ax.set_ylim(depth - 0.4, -0.6)
    ax.axis("off")
    for r, (x, d) in zip(all_rows, pos, strict=True):
        if r.parent >= 0:
            px, pd = pos[r.parent]
            ax.plot([px, x], [pd + 0.2, d - 0.2], color="#555555", linewidth=0.8, zorder=1)
    for r, (x, d) in zip(all_rows, pos, strict=True):
        text = label(r.node, "unicode")
        colour = "#ffffff" if status is None else _FILL[int(status[r.index])]
        round_ = isinstance(r.node, (Condition, IsKnown))
        style = "round,pad=0.3,rounding_size=0.8" if round_ else "square,pad=0.3"
        ax.text(x, d, text, ha="center", va="center", fontsize=8, zorder=3,
                bbox={"boxstyle": style, "facecolor": colour, "edgecolor": "#333333"})
    if title:
        fig.suptitle(title, fontsize=10)
    buffer = io.BytesIO()
    fig.savefig(buffer, format=fmt, dpi=100)
    return buffer.getvalue()

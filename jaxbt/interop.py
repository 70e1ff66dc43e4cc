"""Trees from other libraries: py_trees behaviour trees converted into jaxbt trees.

Only kinds whose semantics jaxbt reproduces tick for tick are converted: Sequence and Selector
with and without memory, Parallel with SuccessOnAll(synchronise=False), the XIsY and Inverter
decorators, Repeat, Retry and PassThrough (a SubTree). Anything else is refused naming the
behaviour's path; py_trees is imported only by the caller.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from jaxbt import nodes as n
from jaxbt.errors import TreeError

_MAPS = ("Inverter", "RunningIsFailure", "RunningIsSuccess", "FailureIsSuccess",
         "FailureIsRunning", "SuccessIsFailure", "SuccessIsRunning")

LeafSource = Mapping[str, Any] | Callable[[Any], n.Node]


class ConversionError(TreeError):
    """A py_trees behaviour has no jaxbt counterpart, or no leaf was given for it."""


def from_py_trees(root: Any, leaves: LeafSource) -> n.Node:
    """Convert a py_trees tree. `leaves` gives the jaxbt leaf of each py_trees leaf: a mapping
    from behaviour name to a Node (or to a function of the behaviour returning one), or one
    function of the behaviour."""
    import py_trees

    def leaf(b: Any, path: str) -> n.Node:
        if callable(leaves) and not isinstance(leaves, Mapping):
            node = leaves(b)
        elif b.name in leaves:
            node = leaves[b.name]
            node = node(b) if callable(node) and not isinstance(node, n.Node) else node
        else:
            raise ConversionError(path, f"no jaxbt leaf given for py_trees behaviour {b.name!r} "
                                  f"({type(b).__name__})")
        if not isinstance(node, n.Node):
            raise ConversionError(path, f"leaves gave {type(node).__name__}, not a Node")
        return node

    def visit(b: Any, path: str) -> n.Node:
        comp, dec = py_trees.composites, py_trees.decorators
        kids = [visit(c, f"{path}/{i}:{c.name}") for i, c in enumerate(b.children)]
        if isinstance(b, comp.Sequence):
            return n.Sequence(kids, memory=bool(b.memory), name=b.name)
        if isinstance(b, comp.Selector):
            return n.Fallback(kids, memory=bool(b.memory), name=b.name)
        if isinstance(b, comp.Parallel):
            policy = b.policy
            if (isinstance(policy, py_trees.common.ParallelPolicy.SuccessOnAll)
                    and not policy.synchronise):
                return n.Parallel(kids, threshold=len(kids), name=b.name)
            raise ConversionError(
                path, f"Parallel policy {type(policy).__name__}"
                f"(synchronise={policy.synchronise}) has no jaxbt counterpart (py_trees fails on "
                "any failure and may skip finished children); use SuccessOnAll(synchronise=False)")
        if isinstance(b, dec.Decorator):
            name = type(b).__name__
            if name in _MAPS and type(b) is getattr(dec, name):
                return getattr(n, name)(kids[0], name=b.name)
            if type(b) is dec.Repeat:
                return n.Repeat(kids[0], int(b.num_success), name=b.name)
            if type(b) is dec.Retry:
                return n.Retry(kids[0], int(b.num_failures), name=b.name)
            if type(b) is dec.PassThrough:
                return n.SubTree(b.name, kids[0])
            raise ConversionError(path, f"py_trees decorator {name} has no jaxbt counterpart")
        if isinstance(b, comp.Composite):
            raise ConversionError(path, f"py_trees composite {type(b).__name__} has no jaxbt "
                                  "counterpart")
        return leaf(b, path)

    try:
        return visit(root, "root")
    except TreeError as e:
        if isinstance(e, ConversionError):
            raise
        raise ConversionError(e.path, e.message) from None

"""A tree's static layout: its nodes in depth-first order with paths, and where each node's
state lives. Shared by the compiler and the reference interpreter so their states agree."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence as SequenceT
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxbt.blackboard import Entry, check_entries
from jaxbt.errors import DuplicateNameError, NotANodeError
from jaxbt.guards import check_structure
from jaxbt.nodes import (
    Fallback,
    LearningControl,
    LearningNode,
    Node,
    Repeat,
    Retry,
    Sequence,
    Timeout,
)


@dataclasses.dataclass(frozen=True)
class NodeInfo:
    """One node of a compiled tree: its index in depth-first order, path, description,
    depth, parent index (-1 for the root) and children's indices."""

    index: int
    path: str
    node: Node
    depth: int
    parent: int
    children: tuple[int, ...]

    @property
    def kind(self) -> str:
        return self.node.kind

    @property
    def name(self) -> str:
        return self.node.name


class TreeState(NamedTuple):
    """What a tree carries from tick to tick (one world; vmap adds a leading axis).

    cursor: int32[n_memory] running child of each composite with memory (0 when not running;
    for a LearningControl with memory, the held child + 1).
    counter: int32[n_counters] successes (Repeat), failures (Retry) or ticks (Timeout) so far.
    blackboard / known / age: per declared entry, its value, whether it holds one, and the
    ticks since it was last set.
    """

    cursor: jax.Array
    counter: jax.Array
    blackboard: dict[str, jax.Array]
    known: dict[str, jax.Array]
    age: dict[str, jax.Array]


class LearningTrace(NamedTuple):
    """Per learning node per tick: whether it was ticked, the flat observation it saw, the
    action it took, the action mask and the policy's extras (meaningful only where ticked)."""

    ticked: jax.Array
    obs: jax.Array
    action: jax.Array
    mask: jax.Array
    extras: Any


class Trace(NamedTuple):
    """Per node (depth-first order of `nodes`): ticked this tick, and the status returned
    (INVALID where not ticked); plus the learning nodes' traces by name. `invalid` flags the
    ticked nodes that returned an out-of-range value this tick (an action's traced status not
    SUCCESS/FAILURE/RUNNING, a learning node's policy choosing outside its action space); they
    tick as FAILURE. `trace.invalid.sum()` counts them. `words` is `ticked` and `status`
    packed as three bitsets (`jaxbt.trace_words`): the cheap form to consume or store."""

    ticked: jax.Array
    status: jax.Array
    learning: dict[str, LearningTrace]
    invalid: Any = None  # bool[n]; None only where a Trace is built by hand
    words: Any = None  # uint32[3, ceil(n / 32)]; None only where a Trace is built by hand


class TickOut(NamedTuple):
    """The result of one tick: the root's status, the command, the next state and the trace."""

    status: jax.Array
    command: dict[str, jax.Array]
    state: TreeState
    trace: Trace


@dataclasses.dataclass(frozen=True)
class TreeLayout:
    """Nodes with paths plus the state slot of each stateful node."""

    nodes: tuple[NodeInfo, ...]
    cursor_slot: dict[int, int]
    counter_slot: dict[int, int]
    learning: tuple[int, ...]
    entries: tuple[Entry, ...]
    persistent: frozenset[int] = frozenset()  # counter slots kept across halts

    def init_state(self) -> TreeState:
        """The state before the first tick: nothing running, every entry unknown."""
        return TreeState(
            cursor=jnp.zeros((len(self.cursor_slot),), jnp.int32),
            counter=jnp.zeros((len(self.counter_slot),), jnp.int32),
            blackboard={e.name: e.initial() for e in self.entries},
            known={e.name: jnp.zeros((), bool) for e in self.entries},
            age={e.name: jnp.zeros((), jnp.int32) for e in self.entries},
        )


def build_layout(root: Node, entries: SequenceT[Entry] = ()) -> TreeLayout:
    """Walk the tree depth-first, naming each node's path and assigning state slots."""
    if not isinstance(root, Node):
        raise NotANodeError("root", f"the tree must be a Node, got {type(root).__name__}")
    check_structure(root)  # cycles and depth, before the recursive walk below
    infos: list[NodeInfo] = []
    cursor: dict[int, int] = {}
    counter: dict[int, int] = {}
    learning: list[int] = []
    learning_names: dict[str, str] = {}
    persistent: set[int] = set()

    def visit(node: Node, path: str, depth: int, parent: int) -> int:
        index = len(infos)
        infos.append(None)  # type: ignore[arg-type]  # placeholder, filled below
        if isinstance(node, (Sequence, Fallback, LearningControl)) and node.memory:
            cursor[index] = len(cursor)
        if isinstance(node, (Repeat, Retry, Timeout)):
            counter[index] = len(counter)
        for slot in getattr(node, "state_slots", lambda: ())():  # jaxbt/kinds.py
            if slot == "cursor":
                cursor[index] = len(cursor)
            else:
                if slot == "persistent":
                    persistent.add(len(counter))
                counter[index] = len(counter)
        if isinstance(node, LearningNode):
            if node.name in learning_names:
                raise DuplicateNameError(
                    path, f"learning node name {node.name!r} is already used by "
                    f"{learning_names[node.name]} (parameters are looked up by name)")
            learning_names[node.name] = path
            learning.append(index)
        kids = tuple(
            visit(child, f"{path}/{i}:{child.name}", depth + 1, index)
            for i, child in enumerate(node.children)
        )
        infos[index] = NodeInfo(index, path, node, depth, parent, kids)
        return index

    visit(root, "root", 0, -1)
    return TreeLayout(tuple(infos), cursor, counter, tuple(learning), check_entries(entries),
                      frozenset(persistent))

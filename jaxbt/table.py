"""A table-driven tick for big trees: statuses and tick masks as arrays, one pass per depth.

The scalar tick (compile.py) emits a chain of masked operations per node; XLA fuses such
chains into every consumer, so its compile time grows much faster than the node count. Here
every leaf is evaluated once (leaves are pure functions of the observation and a blackboard
that no node of a supported tree writes), then statuses go up and tick masks go down the tree
one depth level at a time over padded child tables, so the program size grows with the depth
and the number of leaves only. Only kinds with a table form are supported: conditions,
actions writing commands, Sequence and Fallback (reactive or with memory), Parallel, the
status remaps and sub-trees.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxbt.layout import NodeInfo, TreeLayout
from jaxbt.nodes import Action, Condition, Fallback, Parallel, Sequence, StatusMap, SubTree
from jaxbt.status import FAILURE, INVALID, RUNNING, STATUS_DTYPE, SUCCESS

# Trees with at least this many nodes tick through the table when every node kind allows it.
TABLE_MIN_NODES = 96

_SEQ, _FB, _PAR, _MAP = 0, 1, 2, 3


class UnsupportedError(Exception):
    """Raised while tracing when a leaf does something the table form cannot express."""


@dataclasses.dataclass(frozen=True)
class Level:
    """The composites at one depth and their children (one depth below), padded to K."""

    parents: np.ndarray      # (P,) position of each composite in this level
    kind: np.ndarray         # (P,) _SEQ, _FB, _PAR or _MAP
    cursor_slot: np.ndarray  # (P,) state.cursor slot, -1 without memory
    threshold: np.ndarray    # (P,) Parallel's M (0 otherwise)
    arity: np.ndarray        # (P,)
    children: np.ndarray     # (P, K) position in the next level; padding points at its end
    remap: np.ndarray        # (P, 4) status table (identity unless a StatusMap)
    row_of: np.ndarray       # (len(level),) the composite row of each node; P for leaves
    slot_of_child: np.ndarray  # (len(next level),) flat index into (P, K) of each child


@dataclasses.dataclass(frozen=True)
class TablePlan:
    """The static tables of one tree: levels, where each node sits, its leaves."""

    levels: tuple[np.ndarray, ...]  # node indices (depth-first) at each depth
    parent_pos: tuple[np.ndarray, ...]  # per level > 0: the parent's position one level up
    composite: tuple[Level | None, ...]
    dfs_from_levels: np.ndarray     # gather index from the concatenated levels to DFS order
    leaves: tuple[int, ...]          # node indices of the leaves, depth-first


def _kind(info: NodeInfo) -> int | None:
    node = info.node
    if isinstance(node, Sequence):
        return _SEQ
    if isinstance(node, Fallback):
        return _FB
    if isinstance(node, Parallel):
        return _PAR
    if isinstance(node, (StatusMap, SubTree)):
        return _MAP
    return None


def plan(layout: TreeLayout) -> TablePlan | None:
    """The tables for this tree, or None where some node kind has no table form."""
    infos = layout.nodes
    for info in infos:
        if not info.children and not isinstance(info.node, (Condition, Action)):
            return None
        if info.children and _kind(info) is None:
            return None
    depth = max(info.depth for info in infos) + 1
    levels = [np.array([i.index for i in infos if i.depth == d], np.int32) for d in range(depth)]
    pos = {}
    for lv in levels:
        for p, i in enumerate(lv):
            pos[int(i)] = p
    parent_pos = tuple(np.array([pos[infos[int(i)].parent] for i in lv], np.int32)
                       if d else np.zeros(1, np.int32) for d, lv in enumerate(levels))
    comps: list[Level | None] = []
    for d, lv in enumerate(levels):
        rows = [int(i) for i in lv if infos[int(i)].children]
        if not rows:
            comps.append(None)
            continue
        k = max(len(infos[i].children) for i in rows)
        pad = len(levels[d + 1])
        children = np.full((len(rows), k), pad, np.int32)
        remap = np.tile(np.arange(4, dtype=np.int32), (len(rows), 1))
        slot_of_child = np.zeros(len(levels[d + 1]), np.int32)
        row_of = np.full(len(lv), len(rows), np.int32)
        for r, i in enumerate(rows):
            row_of[pos[i]] = r
            for j, c in enumerate(infos[i].children):
                children[r, j] = pos[c]
                slot_of_child[pos[c]] = r * k + j
            node = infos[i].node
            if isinstance(node, StatusMap):
                for a, b in node.table.items():
                    remap[r, int(a)] = int(b)
        comps.append(Level(
            parents=np.array([pos[i] for i in rows], np.int32),
            kind=np.array([_kind(infos[i]) for i in rows], np.int32),
            cursor_slot=np.array([layout.cursor_slot.get(i, -1) for i in rows], np.int32),
            threshold=np.array([getattr(infos[i].node, "threshold", 0) for i in rows], np.int32),
            arity=np.array([len(infos[i].children) for i in rows], np.int32),
            children=children, remap=remap, row_of=row_of, slot_of_child=slot_of_child))
    order = np.concatenate(levels)
    dfs = np.empty(len(order), np.int32)
    dfs[order] = np.arange(len(order), dtype=np.int32)
    leaves = tuple(i.index for i in infos if not i.children)
    return TablePlan(tuple(levels), parent_pos, tuple(comps), dfs, leaves)


def tick(plan_: TablePlan, infos: tuple[NodeInfo, ...], cursor: Any,
         call: Callable[[NodeInfo], tuple[Any, Mapping[str, Any]]],
         template: Mapping[str, Any]) -> tuple[Any, dict[str, Any], Any, Any, Any]:
    """One world's tick: (root status, command, next cursors, ticked, status) with the trace's
    per-node vectors in depth-first order. `call(info)` evaluates a leaf to (status code,
    command fields written)."""
    code: dict[int, Any] = {}
    writes: dict[str, list[tuple[int, Any]]] = {}
    for i in plan_.leaves:
        status, command = call(infos[i])
        code[i] = status
        for field, value in command.items():
            writes.setdefault(field, []).append((i, value))
    n_levels = len(plan_.levels)
    leaf_at = {i: k for k, i in enumerate(plan_.leaves)}
    leaf_vec = jnp.concatenate([_pack_codes([code[i] for i in plan_.leaves]),
                                jnp.zeros((1,), jnp.int32)])
    status: list[Any] = [None] * n_levels
    extra: list[dict[str, Any]] = [{} for _ in range(n_levels)]
    for d in range(n_levels - 1, -1, -1):
        lv, comp = plan_.levels[d], plan_.composite[d]
        leaf_codes = leaf_vec[np.array([leaf_at.get(int(i), len(leaf_at)) for i in lv])]
        if comp is None:
            status[d] = leaf_codes
            continue
        below = jnp.concatenate([status[d + 1], jnp.zeros((1,), jnp.int32)])
        cs = below[comp.children]  # (P, K)
        extra[d] = e = _composite(comp, cs, cursor)
        rows = jnp.concatenate([e["status"], jnp.zeros((1,), jnp.int32)])[comp.row_of]
        status[d] = jnp.where(jnp.asarray(comp.row_of < len(comp.parents)), rows, leaf_codes)
    ticked = [jnp.ones((1,), bool)]
    chain = [status[0] == RUNNING]  # this node and every ancestor running
    for d in range(1, n_levels):
        e, pp = extra[d - 1], plan_.parent_pos[d]
        reached = e["reached"].reshape(-1)[plan_.composite[d - 1].slot_of_child]
        ticked.append(ticked[d - 1][pp] & reached)
        chain.append(chain[d - 1][pp] & (status[d] == RUNNING))
    slots = [(d, comp) for d, comp in enumerate(plan_.composite) if comp is not None]
    next_cursor = jnp.zeros_like(cursor)
    for d, comp in slots:
        has = comp.cursor_slot >= 0
        if has.any():
            alive = (ticked[d] & chain[d])[comp.parents[has]]
            value = jnp.where(alive, extra[d]["running_child"][np.flatnonzero(has)], 0)
            next_cursor = next_cursor.at[comp.cursor_slot[has]].set(value.astype(cursor.dtype))
    dfs = plan_.dfs_from_levels
    ticked_all = jnp.concatenate(ticked)[dfs]
    code_all = jnp.concatenate(status)[dfs]
    command = dict(template)
    for field, ws in writes.items():
        tmpl = template[field]
        idx = np.array([i for i, _ in ws])
        vals = jnp.stack([jnp.asarray(v, tmpl.dtype) for _, v in ws])
        tk = ticked_all[idx]
        last = len(ws) - 1 - jnp.argmax(tk[::-1])
        command[field] = jnp.where(jnp.any(tk), vals[last], tmpl)
    trace_status = jnp.where(ticked_all, code_all, INVALID).astype(STATUS_DTYPE)
    root = status[0][0].astype(STATUS_DTYPE)
    return root, command, next_cursor, ticked_all, trace_status


def _pack_codes(codes: list[Any]) -> Any:
    """Stack 2-bit status codes cheaply: 16 to a word in elementwise passes, then unpacked in
    one vectorised pass (stacking scalars directly costs XLA one kernel per leaf)."""
    words = []
    for start in range(0, len(codes), 16):
        const, word = 0, None
        for bit, c in enumerate(codes[start:start + 16]):
            if isinstance(c, (int, np.integer)):
                const |= int(c) << (2 * bit)
            else:
                term = jnp.asarray(c, jnp.uint32) << jnp.uint32(2 * bit)
                word = term if word is None else word | term
        words.append(jnp.uint32(const) if word is None else word | jnp.uint32(const))
    packed = jnp.stack([jnp.asarray(w, jnp.uint32) for w in words])
    shifts = jnp.arange(0, 32, 2, dtype=jnp.uint32)
    bits = (packed[:, None] >> shifts[None, :]) & jnp.uint32(3)
    return bits.reshape(-1)[:len(codes)].astype(jnp.int32)


def _composite(comp: Level, cs: Any, cursor: Any) -> dict[str, Any]:
    """Statuses, reached children and running child of one level's composites."""
    p, k = comp.children.shape
    col = np.arange(k, dtype=np.int32)[None, :]
    valid = col < comp.arity[:, None]
    cur = jnp.where(jnp.asarray(comp.cursor_slot >= 0),
                    cursor[np.maximum(comp.cursor_slot, 0)] if cursor.shape[0] else 0, 0)
    eligible = valid & (col >= cur[:, None])
    seq = (comp.kind == _SEQ)[:, None]
    stop = jnp.where(seq, cs != SUCCESS, cs != FAILURE) & eligible
    has = jnp.any(stop, axis=1)
    first = jnp.argmax(stop, axis=1)
    decided = jnp.take_along_axis(cs, first[:, None], axis=1)[:, 0]
    through = jnp.where(comp.kind == _SEQ, SUCCESS, FAILURE)
    ordered = jnp.where(has, decided, through)
    reached_ordered = eligible & (~has[:, None] | (col <= first[:, None]))
    n_succ = jnp.sum((cs == SUCCESS) & valid, axis=1)
    n_fail = jnp.sum((cs == FAILURE) & valid, axis=1)
    succ = n_succ >= comp.threshold
    fail = ~succ & (n_fail > comp.arity - comp.threshold)
    parallel = jnp.where(succ, SUCCESS, jnp.where(fail, FAILURE, RUNNING))
    mapped = jnp.take_along_axis(jnp.asarray(comp.remap), cs[:, :1], axis=1)[:, 0]
    kind = comp.kind
    out = jnp.where(kind == _PAR, parallel, jnp.where(kind == _MAP, mapped, ordered))
    is_ordered = ((kind == _SEQ) | (kind == _FB))[:, None]
    reached = jnp.where(is_ordered, reached_ordered, valid)
    running_child = jnp.where(has & (decided == RUNNING), first, 0)
    return {"status": out.astype(jnp.int32), "reached": reached, "running_child": running_child}

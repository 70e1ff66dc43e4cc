"""Reference interpreter: the textbook recursive tick in plain Python, one world.

It is the oracle the compiled tick is tested against, so it is written for clarity: each node
kind ticks its children in order and returns early, exactly as the algorithms read. Halting is
textbook too: after the tick, a node keeps its memory only if it returned RUNNING and no
ancestor finished or skipped it (a finished or skipped sub-tree is halted and starts afresh).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium.spaces as spaces
import jax
import jax.numpy as jnp
import numpy as np

from jaxbt.blackboard import AGE_LIMIT, BlackboardView
from jaxbt.compile import CompiledTree
from jaxbt.guards import VALID_STATUSES, params_for
from jaxbt.layout import LearningTrace, NodeInfo, TickOut, Trace, TreeState
from jaxbt.learning import action_nvec, feature_spaces, is_multi, observation_size
from jaxbt.nodes import (
    Action,
    Condition,
    Fallback,
    Forget,
    Guard,
    IsKnown,
    LearningAction,
    LearningControl,
    Parallel,
    Remember,
    Repeat,
    Retry,
    Sequence,
    StatusMap,
    SubTree,
    Timeout,
)
from jaxbt.status import FAILURE, INVALID, RUNNING, SUCCESS


def _status(value: Any) -> int:
    s = int(value)
    return s if s in (SUCCESS, RUNNING) else FAILURE


def _flatten(node: Any, values: list[Any]) -> np.ndarray:
    """The flat observation, in numpy: one-hot discrete features, Box features mapped from
    their finite bounds onto [-1, 1]."""
    parts = []
    for space, value in zip(feature_spaces(node), values, strict=True):
        if isinstance(space, spaces.Discrete):
            onehot = np.zeros(int(space.n), np.float32)
            index = int(value) - int(space.start)
            if 0 <= index < space.n:
                onehot[index] = 1.0
            parts.append(onehot)
        else:
            x = np.asarray(value, np.float32).ravel()
            low = np.asarray(space.low, np.float32).ravel()
            high = np.asarray(space.high, np.float32).ravel()
            finite = np.isfinite(low) & np.isfinite(high) & (high > low)
            with np.errstate(invalid="ignore", over="ignore"):
                scaled = 2.0 * (x - low) / (high - low) - 1.0
            parts.append(np.where(finite, scaled, x).astype(np.float32))
    return np.concatenate(parts) if parts else np.zeros(0, np.float32)


class ReferenceTree:
    """Ticks a compiled tree's description the slow, obvious way."""

    def __init__(self, tree: CompiledTree) -> None:
        self.tree = tree
        self.infos = tree.nodes
        self.layout = tree.layout

    def tick(self, params: Any, state: TreeState, obs: Mapping[str, Any],
             key: jax.Array | None = None) -> TickOut:
        """One tick; same inputs and outputs as CompiledTree.tick."""
        return _RefTick(self, params, state, obs, key).run()


class _RefTick:
    def __init__(self, ref: ReferenceTree, params: Any, state: TreeState,
                 obs: Mapping[str, Any], key: jax.Array | None) -> None:
        self.ref = ref
        self.infos = ref.infos
        self.layout = ref.layout
        self.params = params
        self.obs = obs
        self.cursor = [int(c) for c in np.asarray(state.cursor)]
        self.counter = [int(c) for c in np.asarray(state.counter)]
        self.command = {k: np.asarray(v) for k, v in ref.tree.command_template.items()}
        self.values = {k: np.asarray(v) for k, v in state.blackboard.items()}
        self.known = {k: bool(v) for k, v in state.known.items()}
        self.age = {k: int(v) for k, v in state.age.items()}
        for e in self.layout.entries:
            self.age[e.name] = min(self.age[e.name] + 1, AGE_LIMIT)
            if e.forget_after is not None and self.age[e.name] >= e.forget_after:
                self.known[e.name] = False
        self.returned: dict[int, int] = {}
        self.invalid: set[int] = set()  # nodes that returned an out-of-range value
        self.learning: dict[str, LearningTrace] = {}
        self.keys = None
        if self.layout.learning:
            self.keys = jax.random.split(key, len(self.layout.learning))

    def view(self, path: str) -> BlackboardView:
        return BlackboardView(dict(self.values), dict(self.known), path)

    def write(self, command: Mapping[str, Any], bb: Mapping[str, Any]) -> None:
        for field, value in command.items():
            self.command[field] = np.asarray(value, dtype=self.command[field].dtype)
        for name, value in bb.items():
            self.values[name] = np.asarray(value, dtype=self.values[name].dtype)
            self.known[name] = True
            self.age[name] = 0

    # ------------------------------------------------------------ the textbook tick

    def tick(self, i: int) -> int:
        info = self.infos[i]
        status = self._tick(i, info, info.node, info.children)
        self.returned[i] = status
        return status

    def _tick(self, i: int, info: NodeInfo, node: Any, kids: tuple[int, ...]) -> int:
        if isinstance(node, Condition):
            return SUCCESS if bool(node.fn(self.obs, self.view(info.path))) else FAILURE
        if isinstance(node, Action):
            res = node.fn(self.obs, self.view(info.path))
            self.write(res.command, res.blackboard)
            if int(res.status) not in VALID_STATUSES:
                self.invalid.add(i)
            return _status(res.status)
        if isinstance(node, IsKnown):
            return SUCCESS if self.known[node.entry] else FAILURE
        if isinstance(node, Remember):
            self.write({}, {node.entry: node.fn(self.obs, self.view(info.path))})
            return SUCCESS
        if isinstance(node, Forget):
            self.known[node.entry] = False
            return SUCCESS
        if isinstance(node, Sequence):
            start = self.cursor[self.layout.cursor_slot[i]] if node.memory else 0
            for j in range(start, len(kids)):
                s = self.tick(kids[j])
                if s != SUCCESS:
                    self._remember_cursor(i, node, j if s == RUNNING else 0)
                    return s
            self._remember_cursor(i, node, 0)
            return SUCCESS
        if isinstance(node, Fallback):
            start = self.cursor[self.layout.cursor_slot[i]] if node.memory else 0
            for j in range(start, len(kids)):
                s = self.tick(kids[j])
                if s != FAILURE:
                    self._remember_cursor(i, node, j if s == RUNNING else 0)
                    return s
            self._remember_cursor(i, node, 0)
            return FAILURE
        if isinstance(node, Parallel):
            statuses = [self.tick(k) for k in kids]
            if statuses.count(SUCCESS) >= node.threshold:
                return SUCCESS
            if statuses.count(FAILURE) > len(kids) - node.threshold:
                return FAILURE
            return RUNNING
        if isinstance(node, StatusMap):
            s = self.tick(kids[0])
            return int(node.table.get(s, s))
        if isinstance(node, SubTree):
            return self.tick(kids[0])
        if isinstance(node, Guard):
            if self.tick(kids[0]) != SUCCESS:
                return FAILURE
            return self.tick(kids[1])
        if isinstance(node, Repeat):
            slot = self.layout.counter_slot[i]
            s = self.tick(kids[0])
            if s == SUCCESS:
                self.counter[slot] += 1
                return SUCCESS if self.counter[slot] >= node.n else RUNNING
            return s
        if isinstance(node, Retry):
            slot = self.layout.counter_slot[i]
            s = self.tick(kids[0])
            if s == FAILURE:
                self.counter[slot] += 1
                return FAILURE if self.counter[slot] >= node.n else RUNNING
            return s
        if isinstance(node, Timeout):
            slot = self.layout.counter_slot[i]
            s = self.tick(kids[0])
            self.counter[slot] += 1
            if s == RUNNING and self.counter[slot] >= node.ticks:
                return FAILURE
            return s
        if isinstance(node, (LearningAction, LearningControl)):
            return self._learning(i, info, node, kids)
        if hasattr(node, "state_slots"):  # the BT.CPP kinds of jaxbt/kinds.py
            from jaxbt import _kinds_tick

            return _kinds_tick.reference(self, i, node, kids)
        raise TypeError(f"{info.path}: unknown node kind {node.kind}")

    def _remember_cursor(self, i: int, node: Sequence | Fallback, j: int) -> None:
        if node.memory:
            self.cursor[self.layout.cursor_slot[i]] = j

    def _learning(self, i: int, info: NodeInfo, node: Any, kids: tuple[int, ...]) -> int:
        view = self.view(info.path)
        obs_vec = _flatten(node, [f.fn(self.obs, view) for f in node.observation])
        nvec = action_nvec(node)
        if node.masks is None:
            mask = [True] * sum(nvec)
        elif is_multi(node):
            mask = [m is None or bool(m.fn(self.obs, view)) for g in node.masks for m in g]
        else:
            mask = [m is None or bool(m.fn(self.obs, view)) for m in node.masks]
        k = self.layout.learning.index(i)
        params = params_for(self.params, node.name, info.path,
                            node.name not in self.ref.tree.default_policies)
        mask_arr = jnp.asarray(mask, bool)
        action, extras = self.ref.tree.policies[node.name](
            params, obs_vec, mask_arr, self.keys[k])
        action = np.asarray(action).astype(np.int32)
        memory = isinstance(node, LearningControl) and node.memory
        if memory:  # hold the child left RUNNING last tick while it is not masked
            running = self.cursor[self.layout.cursor_slot[i]] - 1
            if running >= 0 and mask[running]:
                action = np.int32(running)
            self.cursor[self.layout.cursor_slot[i]] = int(action) + 1  # kept if still running
        self.learning[node.name] = LearningTrace(
            np.bool_(True), np.asarray(obs_vec), action, np.asarray(mask), extras)
        offsets = np.cumsum((0,) + nvec)
        if any(not any(mask[offsets[g]:offsets[g + 1]]) for g in range(len(nvec))):
            return FAILURE
        choices = [int(a) for a in np.atleast_1d(action)]
        inside = [0 <= a < n for a, n in zip(choices, nvec, strict=True)]
        if not all(inside):  # a group choosing outside its space fails (Trace.invalid)
            self.invalid.add(i)
        statuses = [self.tick(kids[offsets[g] + a]) if inside[g] else FAILURE
                    for g, a in enumerate(choices)]
        if not is_multi(node):
            return statuses[0]
        if all(s == SUCCESS for s in statuses):
            return SUCCESS
        if FAILURE in statuses:
            return FAILURE
        return RUNNING

    # ------------------------------------------------------------ halting and outputs

    def run(self) -> TickOut:
        root = self.tick(0)
        still_running = self._settle()
        cursor = [0] * len(self.cursor)
        counter = [0] * len(self.counter)
        for i, slot in self.layout.cursor_slot.items():
            if still_running[i]:
                cursor[slot] = self.cursor[slot]
        for i, slot in self.layout.counter_slot.items():
            if still_running[i] or slot in self.layout.persistent:
                counter[slot] = self.counter[slot]
        state = TreeState(
            cursor=np.asarray(cursor, np.int32),
            counter=np.asarray(counter, np.int32),
            blackboard={k: np.asarray(v) for k, v in self.values.items()},
            known={k: np.bool_(v) for k, v in self.known.items()},
            age={k: np.int32(v) for k, v in self.age.items()},
        )
        n = len(self.infos)
        trace = Trace(
            ticked=np.asarray([i in self.returned for i in range(n)]),
            status=np.asarray([self.returned.get(i, INVALID) for i in range(n)], np.int8),
            learning=self._learning_traces(),
            invalid=np.asarray([i in self.invalid for i in range(n)]),
        )
        command = {k: np.asarray(v) for k, v in self.command.items()}
        return TickOut(np.int8(root), command, state, trace)

    def _settle(self) -> list[bool]:
        """Which nodes are still running after the tick (not halted by an ancestor)."""
        running = [False] * len(self.infos)

        def visit(i: int, parent_running: bool) -> None:
            running[i] = parent_running and self.returned.get(i) == RUNNING
            for k in self.infos[i].children:
                visit(k, running[i])

        visit(0, True)
        return running

    def _learning_traces(self) -> dict[str, LearningTrace]:
        out = {}
        for i in self.layout.learning:
            node = self.infos[i].node
            if node.name in self.learning:
                out[node.name] = self.learning[node.name]
            else:
                out[node.name] = LearningTrace(
                    np.bool_(False), np.zeros(observation_size(node), np.float32),
                    np.zeros((len(action_nvec(node)),) if is_multi(node) else (), np.int32),
                    np.zeros(sum(action_nvec(node)), bool), None)
        return out


def reference(tree: CompiledTree) -> ReferenceTree:
    """The reference interpreter for a compiled tree (same nodes, layout and policies)."""
    return ReferenceTree(tree)

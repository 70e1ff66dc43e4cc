"""Compile a tree description into a pure, jittable, vmappable tick.

The tick evaluates every node in depth-first order under an "is this node ticked" mask, with
no Python branching on data. A status is carried as two booleans (succeeded, running) that
stay Python constants wherever the tree makes them static (a condition never runs; an action
returning a literal SUCCESS lets its Sequence go on unconditionally), so the traced program
only holds the logic that depends on the observation. State (cursors, counters, blackboard)
is kept only while its node is running, which is how halting a running sub-tree resets it.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from collections.abc import Sequence as SequenceT
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxbt import trace_words
from jaxbt.blackboard import AGE_LIMIT, BlackboardView, Entry
from jaxbt.checks import (
    LeafContext,
    check_action,
    check_condition,
    check_feature,
    check_remember,
)
from jaxbt.errors import ActionOutputError, LearningNodeError
from jaxbt.guards import call_policy, invalid_status, params_for
from jaxbt.layout import (
    LearningTrace,
    NodeInfo,
    TickOut,
    Trace,
    TreeLayout,
    TreeState,
    build_layout,
)
from jaxbt.learning import (
    Policy,
    action_nvec,
    default_policy,
    is_multi,
    observation_size,
    observe_node,
)
from jaxbt.nodes import (
    Action,
    ActionResult,
    Condition,
    Fallback,
    Forget,
    Guard,
    IsKnown,
    LearningControl,
    LearningNode,
    Node,
    Parallel,
    Remember,
    Repeat,
    Retry,
    Sequence,
    StatusMap,
    SubTree,
    Timeout,
)
from jaxbt.status import FAILURE, RUNNING, STATUS_DTYPE, SUCCESS
from jaxbt.table import TABLE_MIN_NODES, TablePlan
from jaxbt.table import plan as table_plan
from jaxbt.table import tick as table_tick

Bool = Any  # a Python bool (known when the tree is compiled) or a traced bool scalar


def _and(a: Bool, b: Bool) -> Bool:
    if a is False or b is False:
        return False
    if a is True:
        return b
    if b is True:
        return a
    return jnp.logical_and(a, b)


def _or(a: Bool, b: Bool) -> Bool:
    if a is True or b is True:
        return True
    if a is False:
        return b
    if b is False:
        return a
    return jnp.logical_or(a, b)


def _not(a: Bool) -> Bool:
    return (not a) if isinstance(a, bool) else jnp.logical_not(a)


def _any(xs: SequenceT[Bool]) -> Bool:
    out: Bool = False
    for x in xs:
        out = _or(out, x)
    return out


def _all(xs: SequenceT[Bool]) -> Bool:
    out: Bool = True
    for x in xs:
        out = _and(out, x)
    return out


def _where(c: Bool, a: Any, b: Any) -> Any:
    if c is True:
        return a
    if c is False:
        return b
    return jnp.where(c, a, b)


def _static_bool(x: Any) -> Bool:
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    return jnp.asarray(x, bool)


class St(NamedTuple):
    """A status as two booleans: succeeded, running (neither: failed)."""

    succ: Bool
    run: Bool

    @property
    def fail(self) -> Bool:
        return _not(_or(self.succ, self.run))

    def of(self, status: int) -> Bool:
        return {SUCCESS: self.succ, FAILURE: self.fail, RUNNING: self.run}[status]

    def code(self) -> Any:
        """The int8 status code."""
        if isinstance(self.succ, bool) and isinstance(self.run, bool):
            return int(SUCCESS if self.succ else RUNNING if self.run else FAILURE)
        return jnp.where(self.succ, jnp.int8(SUCCESS),
                         jnp.where(self.run, jnp.int8(RUNNING), jnp.int8(FAILURE)))


def _status_st(status: Any) -> St:
    if isinstance(status, (int, np.integer)):
        s = int(status)
        return St(s == SUCCESS, s == RUNNING)
    status = jnp.asarray(status)
    return St(status == SUCCESS, status == RUNNING)


DUMMY = St(False, False)


@dataclasses.dataclass(frozen=True, eq=False)
class CompiledTree:
    """A compiled tree: `init(key) -> TreeState` and the pure
    `tick(params, state, obs, key) -> TickOut(status, command, state, trace)` for one world."""

    root: Node
    name: str
    nodes: tuple[NodeInfo, ...]
    layout: TreeLayout
    command_template: dict[str, jax.Array]
    policies: dict[str, Policy]
    table: TablePlan | None = None
    default_policies: frozenset[str] = frozenset()  # nodes ticking the uniform default policy

    @property
    def learning_nodes(self) -> tuple[NodeInfo, ...]:
        """The learning nodes, in depth-first order."""
        return tuple(self.nodes[i] for i in self.layout.learning)

    @property
    def paths(self) -> tuple[str, ...]:
        """Every node's path, in depth-first order."""
        return tuple(info.path for info in self.nodes)

    @functools.cached_property
    def _index(self) -> dict[str, int]:
        return {info.path: info.index for info in self.nodes}

    def index(self, path: str) -> int:
        """The index of the node with this path in `nodes` and in the trace."""
        if path not in self._index:
            raise KeyError(f"no node with path {path!r}")
        return self._index[path]

    def init(self, key: jax.Array | None = None) -> TreeState:
        """The initial state: nothing running, every blackboard entry unknown at its default."""
        del key  # the initial state is deterministic; the key keeps the signature uniform
        return self.layout.init_state()

    def tick(self, params: Any, state: TreeState, obs: Mapping[str, Any],
             key: jax.Array | None = None) -> TickOut:
        """One tick of one world: pure, jittable and vmappable."""
        return _Tick(self, params, state, obs, key).run()


def compile(  # noqa: A001 - the contract names it compile
    tree: Node,
    obs: Mapping[str, Any],
    command: Mapping[str, Any] | None = None,
    blackboard: SequenceT[Entry] = (),
    policies: Mapping[str, Policy] | None = None,
    name: str = "tree",
    table: bool | None = None,
) -> CompiledTree:
    """Check the tree against the example observation and command template, and compile it.

    `table` picks the table-driven tick (jaxbt/table.py: fast to compile for big trees) where
    the tree's node kinds allow it; None picks it for trees of TABLE_MIN_NODES nodes or more."""
    layout = build_layout(tree, blackboard)
    template = {k: jnp.asarray(v) for k, v in (command or {}).items()}
    ctx = LeafContext(obs, layout.entries, template)
    ctx.prefetch([leaf for info in layout.nodes for leaf in _leaf_fns(info)])
    for info in layout.nodes:
        _check_node(ctx, info)
    learning_names = {layout.nodes[i].name for i in layout.learning}
    policies = dict(policies or {})
    for pname in policies:
        if pname not in learning_names:
            raise LearningNodeError(
                f"policies[{pname!r}]", f"no learning node is named {pname!r} "
                f"(learning nodes: {sorted(learning_names)})")
    resolved = {}
    defaults = set()
    for i in layout.learning:
        node = layout.nodes[i].node
        resolved[node.name] = policies.get(node.name) or default_policy(node)
        if not policies.get(node.name):
            defaults.add(node.name)
    if table is None:
        table = len(layout.nodes) >= TABLE_MIN_NODES
    # The table form needs leaves that leave the blackboard alone: decided here from each
    # action's checked result, not while tracing.
    plan = table_plan(layout) if table and not _writes_blackboard(ctx, layout) else None
    return CompiledTree(tree, name, layout.nodes, layout, template, resolved, plan,
                        frozenset(defaults))


def _writes_blackboard(ctx: LeafContext, layout: TreeLayout) -> bool:
    """Whether some action of the tree writes blackboard entries (its abstract result)."""
    for info in layout.nodes:
        if isinstance(info.node, Action):
            out = ctx.trace(info.path, info.node.fn, "action")
            if isinstance(out, ActionResult) and out.blackboard:
                return True
    return False


def _check_node(ctx: LeafContext, info: NodeInfo) -> None:
    node, path = info.node, info.path
    if isinstance(node, Condition):
        check_condition(ctx, path, node)
    elif isinstance(node, Action):
        check_action(ctx, path, node.fn)
    elif isinstance(node, Remember):
        check_remember(ctx, path, node.entry, node.fn)
    elif isinstance(node, (IsKnown, Forget)):
        ctx.entry(path, node.entry)
    elif isinstance(node, LearningNode):
        for j, f in enumerate(node.observation):
            check_feature(ctx, f"{path}/observation[{j}]:{f.name}", f)
        observation_size(node)  # raises for unsupported feature spaces
        for j, m in enumerate(_flat_masks(node)):
            if m is not None:
                check_condition(ctx, f"{path}/mask[{j}]:{m.name}", m)


def _leaf_fns(info: NodeInfo) -> list[tuple[str, Callable]]:
    """The (path, fn) of every function a node calls, with the paths _check_node uses."""
    node, path = info.node, info.path
    if isinstance(node, (Condition, Action, Remember)):
        return [(path, node.fn)]
    if isinstance(node, LearningNode):
        fns = [(f"{path}/observation[{j}]:{f.name}", f.fn) for j, f in enumerate(node.observation)]
        fns += [(f"{path}/mask[{j}]:{m.name}", m.fn)
                for j, m in enumerate(_flat_masks(node)) if m is not None]
        return fns
    return []


def _flat_masks(node: LearningNode) -> tuple[Condition | None, ...]:
    n = sum(action_nvec(node))
    if node.masks is None:
        return (None,) * n
    if is_multi(node):
        return tuple(m for group in node.masks for m in group)
    return tuple(node.masks)


class _Tick:
    """Traces one tick: walks the layout once, emitting masked JAX operations."""

    def __init__(self, tree: CompiledTree, params: Any, state: TreeState,
                 obs: Mapping[str, Any], key: jax.Array | None) -> None:
        self.tree = tree
        self.infos = tree.nodes
        self.layout = tree.layout
        self.params = params
        self.state = state
        self.obs = obs
        self.command = dict(tree.command_template)
        n = len(self.infos)
        self.ticked: list[Bool] = [False] * n
        self.st: list[St] = [DUMMY] * n
        # (node, "cursor" or "counter", slot, value if the node stays running)
        self.pending: list[tuple[int, str, int, Any]] = []
        self.learning: dict[str, LearningTrace] = {}
        self.invalid: list[Bool] = [False] * n  # statuses / actions out of range (Trace.invalid)
        self._age_blackboard()
        self.keys = None
        if self.layout.learning:
            if key is None:
                raise LearningNodeError("root", "a tree with learning nodes needs a tick key")
            self.keys = jax.random.split(key, len(self.layout.learning))

    # ------------------------------------------------------------ blackboard

    def _age_blackboard(self) -> None:
        s = self.state
        self.values = dict(s.blackboard)
        self.known = dict(s.known)
        self.age = dict(s.age)
        for e in self.layout.entries:
            self.age[e.name] = jnp.minimum(s.age[e.name] + 1, AGE_LIMIT)
            if e.forget_after is not None:
                self.known[e.name] = jnp.logical_and(
                    s.known[e.name], self.age[e.name] < e.forget_after)

    def view(self, path: str) -> BlackboardView:
        return BlackboardView(self.values, self.known, path)

    def _write(self, mask: Bool, command: Mapping[str, Any], bb: Mapping[str, Any]) -> None:
        for field, value in command.items():
            tmpl = self.command[field]
            value = jnp.asarray(value, dtype=tmpl.dtype)
            self.command[field] = _where(mask, value, tmpl)
        for name, value in bb.items():
            old = self.values[name]
            self.values[name] = _where(mask, jnp.asarray(value, dtype=old.dtype), old)
            self.known[name] = _or(mask, self.known[name])
            self.age[name] = _where(mask, jnp.int32(0), self.age[name])

    # ------------------------------------------------------------ evaluation

    def run(self) -> TickOut:
        if self.tree.table is not None:
            return self._run_table(self.tree.table)
        root = self.ev(0, True)
        status = jnp.asarray(root.code(), STATUS_DTYPE)
        return TickOut(status, dict(self.command), self._next_state(), self._trace())

    def _run_table(self, plan: TablePlan) -> TickOut:
        invalid: list[Bool] = [False] * len(self.infos)

        def call(info: NodeInfo) -> tuple[Any, Mapping[str, Any]]:
            node = info.node
            if isinstance(node, Condition):
                c = _static_bool(node.fn(self.obs, self.view(info.path)))
                return _where(c, SUCCESS, FAILURE), {}
            res = node.fn(self.obs, self.view(info.path))
            if res.blackboard:
                raise ActionOutputError(
                    info.path, "writes the blackboard, which it did not when the tree was "
                    "compiled (compile chose the table tick)")
            status = jnp.asarray(res.status, jnp.int32)
            invalid[info.index] = bad = invalid_status(res.status)
            if bad is not False:  # out of range: FAILURE, as the scalar tick does
                status = jnp.where(bad, jnp.int32(FAILURE), status)
            return status, res.command

        status, command, cursor, ticked, codes = table_tick(
            plan, self.infos, self.state.cursor, call, self.command)
        state = TreeState(
            cursor=cursor, counter=jnp.zeros((0,), jnp.int32),
            blackboard={k: jnp.asarray(v) for k, v in self.values.items()},
            known={k: jnp.asarray(v, bool) for k, v in self.known.items()},
            age={k: jnp.asarray(v, jnp.int32) for k, v in self.age.items()})
        return TickOut(status, command, state,
                       Trace(ticked, codes, {}, _bit_vector(invalid) & ticked,
                             trace_words.pack_trace(ticked, codes)))

    def ev(self, i: int, mask: Bool) -> St:
        """Evaluate node i as if ticked, applying its effects under `mask`."""
        self.ticked[i] = mask
        if mask is False:
            return DUMMY
        info = self.infos[i]
        node = info.node
        st = self._eval(i, info, node, mask)
        self.st[i] = st
        return st

    def _eval(self, i: int, info: NodeInfo, node: Node, mask: Bool) -> St:
        kids = info.children
        if isinstance(node, Condition):
            return St(_static_bool(node.fn(self.obs, self.view(info.path))), False)
        if isinstance(node, Action):
            res = node.fn(self.obs, self.view(info.path))
            self._write(mask, res.command, res.blackboard)
            self.invalid[i] = _and(mask, invalid_status(res.status))
            return _status_st(res.status)
        if isinstance(node, IsKnown):
            return St(self.known[node.entry], False)
        if isinstance(node, Remember):
            value = node.fn(self.obs, self.view(info.path))
            self._write(mask, {}, {node.entry: value})
            return St(True, False)
        if isinstance(node, Forget):
            self.known[node.entry] = _and(_not(mask), self.known[node.entry])
            return St(True, False)
        if isinstance(node, Sequence):
            return self._sequence(i, node, kids, mask)
        if isinstance(node, Fallback):
            return self._fallback(i, node, kids, mask)
        if isinstance(node, Parallel):
            return self._parallel(node, kids, mask)
        if isinstance(node, StatusMap):
            s = self.ev(kids[0], mask)
            table = {k: node.table.get(k, k) for k in (SUCCESS, FAILURE, RUNNING)}
            return St(_any([s.of(k) for k, v in table.items() if v == SUCCESS]),
                      _any([s.of(k) for k, v in table.items() if v == RUNNING]))
        if isinstance(node, SubTree):
            return self.ev(kids[0], mask)
        if isinstance(node, Guard):
            c = self.ev(kids[0], mask).succ
            s = self.ev(kids[1], _and(mask, c))
            return St(_and(c, s.succ), _and(c, s.run))
        if isinstance(node, (Repeat, Retry, Timeout)):
            return self._counted(i, node, kids[0], mask)
        if isinstance(node, LearningNode):
            return self._learning(i, info, node, kids, mask)
        if hasattr(node, "state_slots"):  # the BT.CPP kinds of jaxbt/kinds.py
            from jaxbt import _kinds_tick

            return _kinds_tick.compiled(self, i, node, kids, mask)
        raise TypeError(f"{info.path}: cannot compile node kind {node.kind}")

    def _cursor(self, i: int) -> jax.Array:
        return self.state.cursor[self.layout.cursor_slot[i]]

    def _through_children(self, i: int, memory: bool, kids: tuple[int, ...], mask: Bool,
                          passes: str) -> tuple[Bool, Bool]:
        """Tick children in order while each returns `passes` ("succ" for a Sequence, "fail" for
        a Fallback); return (went through every child, some ticked child is running)."""
        cursor = self._cursor(i) if memory else None
        go: Bool = True  # child j is reached (every earlier ticked child passed)
        run: Bool = False
        running_child: Any = 0
        for j, k in enumerate(kids):
            if cursor is not None:
                go = (cursor == 0) if j == 0 else _or(cursor == j, go)
            s = self.ev(k, _and(mask, go))
            here = _and(go, s.run)
            run = _or(run, here)
            if cursor is not None:
                running_child = _where(here, j, running_child)
            go = _and(go, getattr(s, passes))
        if cursor is not None:
            self.pending.append((i, "cursor", self.layout.cursor_slot[i], running_child))
        return go, run

    def _sequence(self, i: int, node: Sequence, kids: tuple[int, ...], mask: Bool) -> St:
        go, run = self._through_children(i, node.memory, kids, mask, "succ")
        return St(go, run)

    def _fallback(self, i: int, node: Fallback, kids: tuple[int, ...], mask: Bool) -> St:
        go, run = self._through_children(i, node.memory, kids, mask, "fail")
        # succeeded = neither failed through nor running: folds to a constant more often
        return St(_not(_or(go, run)), run)

    def _parallel(self, node: Parallel, kids: tuple[int, ...], mask: Bool) -> St:
        sts = [self.ev(k, mask) for k in kids]
        n, m = len(kids), node.threshold
        if m == n:
            succ = _all([s.succ for s in sts])
            fail = _and(_not(succ), _any([s.fail for s in sts]))
        elif m == 1:
            succ = _any([s.succ for s in sts])
            fail = _all([s.fail for s in sts])
        else:
            succ = _count(s.succ for s in sts) >= m
            fail = _and(_not(succ), _count(s.fail for s in sts) > n - m)
        return St(succ, _not(_or(succ, fail)))

    def _counted(self, i: int, node: Repeat | Retry | Timeout, kid: int, mask: Bool) -> St:
        slot = self.layout.counter_slot[i]
        count = self.state.counter[slot]
        s = self.ev(kid, mask)
        if isinstance(node, Repeat):
            done = count + 1 >= node.n
            out = St(_and(s.succ, done), _or(s.run, _and(s.succ, jnp.logical_not(done))))
            nxt = count + jnp.asarray(s.succ, jnp.int32)
        elif isinstance(node, Retry):
            spent = count + 1 >= node.n
            out = St(s.succ, _or(s.run, _and(s.fail, jnp.logical_not(spent))))
            nxt = count + jnp.asarray(s.fail, jnp.int32)
        else:
            out = St(s.succ, _and(s.run, count + 1 < node.ticks))
            nxt = count + 1
        self.pending.append((i, "counter", slot, nxt))
        return out

    def _learning(self, i: int, info: NodeInfo, node: LearningNode, kids: tuple[int, ...],
                  mask: Bool) -> St:
        obs_vec, action_mask = observe_node(node, self.obs, self.view(info.path))
        k = self.layout.learning.index(i)
        params = _params_for(self.tree, self.params, node.name)
        action, extras = call_policy(self.tree.policies[node.name], params, obs_vec,
                                     action_mask, self.keys[k], node.name, info.path)
        action = jnp.asarray(action)
        nvec = action_nvec(node)
        multi = is_multi(node)
        want = (len(nvec),) if multi else ()
        if action.shape != want or not jnp.issubdtype(action.dtype, jnp.integer):
            raise LearningNodeError(
                info.path, f"policy returned action {action.dtype}{list(action.shape)}, "
                f"expected an integer array of shape {list(want)}")
        action = action.astype(jnp.int32)
        held = None
        if isinstance(node, LearningControl) and node.memory:
            running = self._cursor(i) - 1  # the child left RUNNING last tick, or -1
            held = (running >= 0) & action_mask[jnp.clip(running, 0, action_mask.shape[0] - 1)]
            action = jnp.where(held, running, action)
        self.learning[node.name] = LearningTrace(
            jnp.asarray(mask, bool), obs_vec, action, action_mask, extras)
        offsets = np.cumsum((0,) + nvec)
        group_sts = []
        ok: Bool = True
        outside: Bool = False  # a choice outside the node's action space
        for g, n in enumerate(nvec):
            ok = _and(ok, jnp.any(action_mask[offsets[g]:offsets[g + 1]]))
            a = action[g] if multi else action
            outside = _or(outside, (a < 0) | (a >= n))
        self.invalid[i] = _and(mask, _and(ok, outside))
        for g, n in enumerate(nvec):
            a = action[g] if multi else action
            succ: Bool = False
            run: Bool = False
            for j in range(n):
                chosen = jnp.logical_and(ok, a == j)
                s = self.ev(kids[offsets[g] + j], _and(mask, chosen))
                succ = _or(succ, _and(chosen, s.succ))
                run = _or(run, _and(chosen, s.run))
            group_sts.append(St(succ, run))
        if held is not None:  # alive (ticked and running) keeps it; otherwise it resets to 0
            self.pending.append((i, "cursor", self.layout.cursor_slot[i], action + 1))
        if not multi:
            return group_sts[0]
        succ = _all([s.succ for s in group_sts])
        fail = _any([s.fail for s in group_sts])
        return St(succ, _and(_not(fail), _not(succ)))

    # ------------------------------------------------------------ outputs

    def _alive(self) -> Callable[[int], Bool]:
        memo: dict[int, Bool] = {-1: True}

        def running_chain(i: int) -> Bool:
            if i not in memo:
                memo[i] = _and(self.st[i].run, running_chain(self.infos[i].parent))
            return memo[i]

        return lambda i: _and(self.ticked[i], running_chain(i))

    def _next_state(self) -> TreeState:
        alive = self._alive()
        cursor: list[Any] = [None] * len(self.layout.cursor_slot)
        counter: list[Any] = [None] * len(self.layout.counter_slot)
        for i, kind, slot, value in self.pending:
            if kind == "persist":  # kept across halts (kinds.SequenceWithMemory, RunOnce)
                counter[slot] = jnp.asarray(value, jnp.int32)
                continue
            target = cursor if kind == "cursor" else counter
            target[slot] = _where(alive(i), jnp.asarray(value, jnp.int32), jnp.int32(0))
        # Nodes under a statically unticked branch were never evaluated: they reset.
        cursor = [jnp.int32(0) if v is None else v for v in cursor]
        counter = [self.state.counter[k] if v is None and k in self.layout.persistent
                   else jnp.int32(0) if v is None else v for k, v in enumerate(counter)]
        return TreeState(
            cursor=_stack(cursor, jnp.int32),
            counter=_stack(counter, jnp.int32),
            blackboard={k: jnp.asarray(v) for k, v in self.values.items()},
            known={k: jnp.asarray(v, bool) for k, v in self.known.items()},
            age={k: jnp.asarray(v, jnp.int32) for k, v in self.age.items()},
        )

    def _trace(self) -> Trace:
        ticked_words = trace_words.pack_flags(self.ticked)
        words = jnp.stack([ticked_words,  # a node not ticked has no status, whatever st says
                           trace_words.pack_flags([s.succ for s in self.st]) & ticked_words,
                           trace_words.pack_flags([s.run for s in self.st]) & ticked_words])
        ticked, status = trace_words.unpack(words, len(self.st))
        learning = dict(self.learning)
        for i in self.layout.learning:  # learning nodes under statically unticked branches
            node = self.infos[i].node
            if node.name not in learning:
                key = self.keys[self.layout.learning.index(i)]
                learning[node.name] = _idle_learning_trace(self.tree, node, self.params, key)
        return Trace(ticked, status, learning, _bit_vector(self.invalid), words)


def _bit_vector(flags: list[Bool]) -> jax.Array:
    """Stack per-node booleans cheaply: packed 32 to a word in one elementwise pass, then
    unpacked in one vectorised pass (`jaxbt.trace_words`). Stacking scalars directly makes XLA
    emit one kernel per node (a minor-axis concatenate under vmap), slow to compile and run."""
    if not flags:
        return jnp.zeros((0,), bool)
    return trace_words.unpack_flags(trace_words.pack_flags(flags), len(flags))


def _count(xs: Any) -> Any:
    total: Any = 0
    for x in xs:
        total = total + (int(x) if isinstance(x, bool) else jnp.asarray(x, jnp.int32))
    return total


def _stack(xs: list[Any], dtype: Any) -> jax.Array:
    if not xs:
        return jnp.zeros((0,), dtype)
    return jnp.stack([jnp.asarray(x, dtype) for x in xs])


def _params_for(tree: CompiledTree, params: Any, name: str) -> Any:
    """`params[name]` for learning node `name` (jaxbt.guards.params_for: refuses by path)."""
    path = next(tree.nodes[i].path for i in tree.layout.learning if tree.nodes[i].name == name)
    return params_for(params, name, path, name not in tree.default_policies)


def _idle_learning_trace(tree: CompiledTree, node: LearningNode, params: Any,
                         key: jax.Array) -> LearningTrace:
    """A trace for a learning node that can never be ticked: zeros of the policy's shapes."""
    d = observation_size(node)
    nvec = action_nvec(node)
    policy = tree.policies[node.name]
    obs = jnp.zeros((d,), jnp.float32)
    mask = jnp.ones((sum(nvec),), bool)
    action, extras = jax.eval_shape(
        policy, _params_for(tree, params, node.name), obs, mask, key)
    zeros = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), extras)
    action = jnp.zeros(action.shape, jnp.int32)
    return LearningTrace(jnp.asarray(False), obs, action, mask, zeros)

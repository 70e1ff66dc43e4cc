"""The compiled and the reference tick of the node kinds in jaxbt/kinds.py.

`compiled` emits masked JAX for one node inside the compiler's walk (jaxbt/compile.py);
`reference` is the textbook loop for the reference interpreter (jaxbt/reference.py).
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp

from jaxbt.compile import St, _and, _any, _not, _or, _where
from jaxbt.kinds import IfThenElse, ParallelMemory, RunOnce, SequenceWithMemory, TimeLimit
from jaxbt.status import FAILURE, RUNNING, SUCCESS

_SUCC_BIT = 15  # ParallelMemory: bit j = child j finished, bit 15 + j = child j succeeded


def _i32(x: Any) -> Any:
    return jnp.asarray(x, jnp.int32)


# ---------------------------------------------------------------- compiled


def compiled(t: Any, i: int, node: Any, kids: tuple[int, ...], mask: Any) -> St:
    """Evaluate node i of a kinds.py kind under `mask` in the compiler's _Tick `t`."""
    if isinstance(node, IfThenElse):
        return _if_then_else(t, i, node, kids, mask)
    if isinstance(node, ParallelMemory):
        return _parallel_memory(t, i, node, kids, mask)
    if isinstance(node, SequenceWithMemory):
        return _sequence_with_memory(t, i, kids, mask)
    if isinstance(node, RunOnce):
        return _run_once(t, i, kids[0], mask)
    if isinstance(node, TimeLimit):
        slot = t.layout.counter_slot[i]
        count = t.state.counter[slot]
        expired = count >= node.ticks
        s = t.ev(kids[0], _and(mask, _not(expired)))
        t.pending.append((i, "counter", slot, count + 1))
        return St(_and(_not(expired), s.succ), _and(_not(expired), s.run))
    raise TypeError(f"not a kinds.py node: {type(node).__name__}")


def _if_then_else(t: Any, i: int, node: IfThenElse, kids: tuple[int, ...], mask: Any) -> St:
    has_else = len(kids) == 3
    if not node.memory:  # WhileDoElse: reactive
        c = t.ev(kids[0], mask)
        th = t.ev(kids[1], _and(mask, c.succ))
        el = t.ev(kids[2], _and(mask, c.fail)) if has_else else St(False, False)
        succ = _or(_and(c.succ, th.succ), _and(c.fail, el.succ) if has_else else False)
        run = _any([c.run, _and(c.succ, th.run), _and(c.fail, el.run) if has_else else False])
        return St(succ, run)
    cur = t._cursor(i)
    at_cond = cur == 0
    c = t.ev(kids[0], _and(mask, at_cond))
    on_fail = 2 if has_else else 0
    branch = jnp.where(at_cond, _where(c.succ, 1, _where(c.fail, on_fail, 0)), cur)
    then_on, else_on = branch == 1, branch == 2
    th = t.ev(kids[1], _and(mask, then_on))
    el = t.ev(kids[2], _and(mask, else_on)) if has_else else St(False, False)
    succ = _or(_and(then_on, th.succ), _and(else_on, el.succ))
    run = _any([_and(at_cond, c.run), _and(then_on, th.run), _and(else_on, el.run)])
    t.pending.append((i, "cursor", t.layout.cursor_slot[i], branch))
    return St(succ, run)


def _parallel_memory(t: Any, i: int, node: ParallelMemory, kids: tuple[int, ...],
                     mask: Any) -> St:
    slot = t.layout.counter_slot[i]
    bits = t.state.counter[slot]
    n = len(kids)
    need, fails = node.success_threshold, node.failure_threshold
    done = [((bits >> j) & 1) == 1 for j in range(n)]
    won = [((bits >> (_SUCC_BIT + j)) & 1) == 1 for j in range(n)]
    n_succ = sum(_i32(w) for w in won)
    n_fail = sum(_i32(jnp.logical_and(d, jnp.logical_not(w))) for d, w in zip(done, won,
                                                                              strict=True))
    decided: Any = False
    out_succ: Any = False
    out_fail: Any = False
    new_bits = bits
    for j, k in enumerate(kids):
        ticked = _and(mask, _and(_not(decided), jnp.logical_not(done[j])))
        s = t.ev(k, ticked)
        got_s, got_f = _and(ticked, s.succ), _and(ticked, s.fail)
        n_succ = n_succ + _i32(got_s)
        n_fail = n_fail + _i32(got_f)
        new_bits = new_bits | (_i32(_or(got_s, got_f)) << j) | (_i32(got_s) << (_SUCC_BIT + j))
        if not node.wait_all:
            now_s = _and(_not(decided), n_succ >= need)
            now_f = _and(_and(_not(decided), _not(now_s)),
                         jnp.logical_or(n - n_fail < need, n_fail == fails))
            out_succ, out_fail = _or(out_succ, now_s), _or(out_fail, now_f)
            decided = _or(decided, _or(now_s, now_f))
    if node.wait_all:
        full = (1 << n) - 1
        finished = (new_bits & full) == full
        out_fail = jnp.logical_and(finished, n_fail >= fails)
        out_succ = jnp.logical_and(finished, n_fail < fails)
    t.pending.append((i, "counter", slot, new_bits))
    return St(out_succ, _not(_or(out_succ, out_fail)))


def _sequence_with_memory(t: Any, i: int, kids: tuple[int, ...], mask: Any) -> St:
    pslot = t.layout.counter_slot[i]
    p = t.state.counter[pslot]
    child_running = t._cursor(i) == 1
    n = len(kids)
    cont: Any = False  # reached by the previous child succeeding after RUNNING
    new_p: Any = p
    new_r: Any = 0
    succ: Any = False
    run: Any = False
    for j, k in enumerate(kids):
        start = p == j
        reached = _and(mask, _or(start, cont))
        first_tick = jnp.logical_not(jnp.logical_and(start, child_running))
        s = t.ev(k, reached)
        stop_run, stop_fail = _and(reached, s.run), _and(reached, s.fail)
        ok = _and(reached, s.succ)
        new_p = _where(_or(stop_run, stop_fail), j, new_p)
        new_r = _where(stop_run, 1, new_r)
        run = _or(run, stop_run)
        if j < n - 1:
            wake = _and(ok, first_tick)  # BT.CPP's wake-up return: RUNNING, next child next tick
            new_p = _where(wake, j + 1, new_p)
            new_r = _where(wake, 0, new_r)
            run = _or(run, wake)
            cont = _and(ok, _not(first_tick))
        else:
            new_p = _where(ok, 0, new_p)
            new_r = _where(ok, 0, new_r)
            succ = ok
    t.pending.append((i, "cursor", t.layout.cursor_slot[i], new_r))
    t.pending.append((i, "persist", pslot, _where(mask, new_p, p)))
    return St(succ, run)


def _run_once(t: Any, i: int, kid: int, mask: Any) -> St:
    slot = t.layout.counter_slot[i]
    stored = t.state.counter[slot]
    done = stored != 0
    s = t.ev(kid, _and(mask, jnp.logical_not(done)))
    finished = _and(_and(mask, jnp.logical_not(done)), _not(s.run))
    code = _i32(jnp.asarray(s.code()))
    t.pending.append((i, "persist", slot, jnp.where(finished, code, stored)))
    succ = jnp.where(done, stored == SUCCESS, s.succ)
    run = _and(jnp.logical_not(done), s.run)
    return St(succ, run)


# ---------------------------------------------------------------- reference


def reference(r: Any, i: int, node: Any, kids: tuple[int, ...]) -> int:
    """Tick node i of a kinds.py kind in the reference interpreter's _RefTick `r`."""
    layout = r.layout
    if isinstance(node, IfThenElse):
        if not node.memory:
            c = r.tick(kids[0])
            if c == RUNNING:
                return RUNNING
            if c == SUCCESS:
                return r.tick(kids[1])
            return r.tick(kids[2]) if len(kids) == 3 else FAILURE
        slot = layout.cursor_slot[i]
        branch = r.cursor[slot]
        if branch == 0:
            c = r.tick(kids[0])
            if c == RUNNING:
                return RUNNING
            if c == FAILURE and len(kids) == 2:
                return FAILURE
            branch = 1 if c == SUCCESS else 2
        s = r.tick(kids[branch])
        r.cursor[slot] = branch if s == RUNNING else 0
        return s
    if isinstance(node, ParallelMemory):
        slot = layout.counter_slot[i]
        bits = r.counter[slot]
        n = len(kids)
        done = [bool(bits >> j & 1) for j in range(n)]
        won = [bool(bits >> (_SUCC_BIT + j) & 1) for j in range(n)]
        n_succ = sum(won)
        n_fail = sum(d and not w for d, w in zip(done, won, strict=True))
        for j in range(n):
            if not done[j]:
                s = r.tick(kids[j])
                if s != RUNNING:
                    done[j], won[j] = True, s == SUCCESS
                    n_succ += s == SUCCESS
                    n_fail += s == FAILURE
            if not node.wait_all:
                if n_succ >= node.success_threshold:
                    return SUCCESS
                if n - n_fail < node.success_threshold or n_fail == node.failure_threshold:
                    return FAILURE
        r.counter[slot] = sum((d << j) | (w << (_SUCC_BIT + j))
                              for j, (d, w) in enumerate(zip(done, won, strict=True)))
        if node.wait_all and all(done):
            return FAILURE if n_fail >= node.failure_threshold else SUCCESS
        return RUNNING
    if isinstance(node, SequenceWithMemory):
        pslot, cslot = layout.counter_slot[i], layout.cursor_slot[i]
        idx = r.counter[pslot]
        child_running = r.cursor[cslot] == 1
        r.cursor[cslot] = 0
        while idx < len(kids):
            first_tick = not (idx == r.counter[pslot] and child_running)
            s = r.tick(kids[idx])
            if s != SUCCESS:
                r.counter[pslot] = idx
                r.cursor[cslot] = int(s == RUNNING)
                return s
            idx += 1
            if first_tick and idx < len(kids):
                r.counter[pslot] = idx
                return RUNNING
        r.counter[pslot] = 0
        return SUCCESS
    if isinstance(node, RunOnce):
        slot = layout.counter_slot[i]
        if r.counter[slot]:
            return r.counter[slot]
        s = r.tick(kids[0])
        if s != RUNNING:
            r.counter[slot] = s
        return s
    if isinstance(node, TimeLimit):
        slot = layout.counter_slot[i]
        if r.counter[slot] >= node.ticks:
            return FAILURE
        r.counter[slot] += 1
        return r.tick(kids[0])
    raise TypeError(f"not a kinds.py node: {type(node).__name__}")

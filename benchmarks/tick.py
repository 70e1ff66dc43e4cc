"""Tick throughput of the Figure 13 tree: jaxbt's compiled tick beside py_trees, plain Python,
numpy and a hand-fused `jnp.where` version of the same logic, plus compile and tick time of
generated trees of 100 and 1000 nodes.

Protocol: the jax variants run T ticks as one jitted `lax.scan` over random observations
generated before the timed region, and consume each tick's status and command by folding them
into a per-world int32 checksum (as a rollout feeds the command to the simulator; nothing is dead
code). `jaxbt_full_trace` also folds every node's ticked flag and status into it;
`jaxbt_trace_words` folds the same trace in its packed form (`Trace.words`: three 32-bit
bitsets per 32 nodes, `jaxbt.trace_words`); `jaxbt_trace_stored` and `jaxbt_words_stored`
return the whole per-tick trace, (T, B, n) arrays or (T, B, 3, words), instead. Host variants
(numpy, plain Python, py_trees) tick the same kind of observations. All variants are checked to
agree with plain Python on a shared sample before timing; variants are timed in interleaved
rounds (medians) so a busy machine slows them alike, in a new random order each round, each sample
preceded by one untimed call and repeated to last at least 30 ms (quick) or 100 ms; ratios
against the fused version are taken round by round (median and range). Generated trees of
10..1000 nodes are compiled and ticked in child processes with a time limit.

    python benchmarks/tick.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import _report  # noqa: E402

from sims import constants  # noqa: E402
from sims.commands import KEEP  # noqa: E402

SUCCESS, FAILURE, RUNNING = 1, 2, 3
IN_RANGE, SAFE = constants.REACH, constants.SAFE_DISTANCE
OUTPUTS = ("status", "forward", "strafe", "attack", "look_at_enemy")


# ----------------------------------------------------------------------------- observations
def random_obs_numpy(rng: np.random.Generator, shape: tuple[int, ...]) -> dict[str, np.ndarray]:
    """Random Figure 13 observations with every branch of the tree taken often."""
    return {
        "enemy_close": rng.random(shape) < 0.8,
        "enemy_distance": rng.uniform(0.0, 6.0, shape).astype(np.float32),
        "enemy_targeted": rng.random(shape) < 0.5,
    }


# ----------------------------------------------------------------------------- plain Python
def figure13_plain(close: bool, distance: float, targeted: bool) -> tuple[int, int, int, int, bool]:
    """One agent's Figure 13 tick as ordinary Python: (status, forward, strafe, attack, look)."""
    if not close:
        return FAILURE, KEEP, KEEP, KEEP, False
    if not distance < IN_RANGE:
        return RUNNING, 1, KEEP, KEEP, False
    if not distance > SAFE:
        return RUNNING, -1, KEEP, KEEP, False
    return SUCCESS, 0, -1, 1, not targeted


def run_plain(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Tick every agent of every tick in a Python loop; obs arrays are (T, B)."""
    close = obs["enemy_close"].tolist()
    dist = obs["enemy_distance"].tolist()
    targ = obs["enemy_targeted"].tolist()
    rows = [
        [figure13_plain(c, d, g) for c, d, g in zip(cs, ds, gs, strict=True)]
        for cs, ds, gs in zip(close, dist, targ, strict=True)
    ]
    arr = np.asarray(rows, dtype=np.int32)  # (T, B, 5)
    return {name: arr[..., i] for i, name in enumerate(OUTPUTS)}


# ----------------------------------------------------------------------------- numpy
def figure13_numpy(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The Figure 13 tick vectorised over any leading shape with numpy."""
    close, dist, targ = obs["enemy_close"], obs["enemy_distance"], obs["enemy_targeted"]
    far = close & ~(dist < IN_RANGE)
    near = close & ~far & ~(dist > SAFE)
    done = close & ~far & ~near
    status = np.where(~close, FAILURE, np.where(done, SUCCESS, RUNNING)).astype(np.int8)
    forward = np.where(far, 1, np.where(near, -1, np.where(done, 0, KEEP))).astype(np.int32)
    strafe = np.where(done, -1, KEEP).astype(np.int32)
    attack = np.where(done, 1, KEEP).astype(np.int32)
    return {"status": status, "forward": forward, "strafe": strafe, "attack": attack,
            "look_at_enemy": done & ~targ}


# ----------------------------------------------------------------------------- py_trees
def make_py_trees_agent():
    """One py_trees Figure 13 tree per agent; returns (root, io), io holding obs and command."""
    import py_trees
    from py_trees.common import Status

    class IO:
        obs: dict = {}
        command: dict = {}

    io = IO()

    class Cond(py_trees.behaviour.Behaviour):
        def __init__(self, name, test):
            super().__init__(name)
            self.test = test

        def update(self):
            return Status.SUCCESS if self.test(io.obs) else Status.FAILURE

    class Act(py_trees.behaviour.Behaviour):
        def __init__(self, name, status, **fields):
            super().__init__(name)
            self.result, self.fields = status, fields

        def update(self):
            io.command.update(self.fields)
            return self.result

    def fallback(name, *children):
        return py_trees.composites.Selector(name, memory=False, children=list(children))

    root = py_trees.composites.Sequence("figure13", memory=False, children=[
        Cond("enemy close?", lambda o: o["enemy_close"]),
        fallback("approach", Cond("enemy in range?", lambda o: o["enemy_distance"] < IN_RANGE),
                 Act("move forward", Status.RUNNING, forward=1)),
        fallback("retreat", Cond("safe distance?", lambda o: o["enemy_distance"] > SAFE),
                 Act("move backward", Status.RUNNING, forward=-1)),
        Act("stop move", Status.SUCCESS, forward=0),
        fallback("aim", Cond("enemy targeted?", lambda o: o["enemy_targeted"]),
                 Act("target enemy", Status.SUCCESS, look_at_enemy=True)),
        Act("move left", Status.SUCCESS, strafe=-1),
        Act("start attack", Status.SUCCESS, attack=1),
    ])
    root.setup_with_descendants()
    return root, io


def run_py_trees(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Tick one py_trees tree per agent, agent by agent, tick by tick; obs arrays are (T, B)."""
    from py_trees.common import Status

    codes = {Status.SUCCESS: SUCCESS, Status.FAILURE: FAILURE, Status.RUNNING: RUNNING}
    T, B = obs["enemy_close"].shape
    agents = [make_py_trees_agent() for _ in range(B)]
    out = np.zeros((T, B, len(OUTPUTS)), np.int32)
    close = obs["enemy_close"].tolist()
    dist = obs["enemy_distance"].tolist()
    targ = obs["enemy_targeted"].tolist()
    for t in range(T):
        for b, (root, io) in enumerate(agents):
            io.obs = {"enemy_close": close[t][b], "enemy_distance": dist[t][b],
                      "enemy_targeted": targ[t][b]}
            io.command = {"forward": KEEP, "strafe": KEEP, "attack": KEEP, "look_at_enemy": False}
            root.tick_once()
            c = io.command
            out[t, b] = (codes[root.status], c["forward"], c["strafe"], c["attack"],
                         c["look_at_enemy"])
    return {name: out[..., i] for i, name in enumerate(OUTPUTS)}


# ----------------------------------------------------------------------------- fused jax
def figure13_fused(obs):
    """The Figure 13 tick hand-fused into `jnp.where`s: the limit a compiler can reach."""
    import jax.numpy as jnp

    close, dist, targ = obs["enemy_close"], obs["enemy_distance"], obs["enemy_targeted"]
    far = close & ~(dist < IN_RANGE)
    near = close & ~far & ~(dist > SAFE)
    done = close & ~far & ~near
    status = jnp.where(~close, FAILURE, jnp.where(done, SUCCESS, RUNNING)).astype(jnp.int8)
    forward = jnp.where(far, 1, jnp.where(near, -1, jnp.where(done, 0, KEEP))).astype(jnp.int32)
    strafe = jnp.where(done, -1, KEEP).astype(jnp.int32)
    attack = jnp.where(done, 1, KEEP).astype(jnp.int32)
    return {"status": status, "forward": forward, "strafe": strafe, "attack": attack,
            "look_at_enemy": done & ~targ}


# ----------------------------------------------------------------------------- scan harness
def scan_runner(batched_tick, consume, store_trace: bool = False):
    """jit(lax.scan) of `batched_tick(state, obs_t, key) -> (state, outputs)` over (T, B) obs.

    `consume(acc, outputs)` folds each tick's outputs into a per-world checksum, so nothing the
    variant computes is dead code for XLA (as in a rollout, where the command feeds the
    simulator). With store_trace the per-tick trace is also returned, stacked (T, B, n)."""
    import jax

    def run(key, state, acc, obs):
        def body(c, obs_t):
            state, acc, key = c
            key, sub = jax.random.split(key)
            state, out = batched_tick(state, obs_t, sub)
            ys = None
            if store_trace:
                ys = out["trace_words"] if "trace_words" in out else (out["trace_ticked"],
                                                                      out["trace_status"])
            return (state, consume(acc, out), key), ys

        (state, acc, _), ys = jax.lax.scan(body, (state, acc, key), obs)
        return state, acc, ys

    return jax.jit(run)


def _fold(out):
    """One int32 per world that changes with every output (status and command fields)."""
    import jax.numpy as jnp

    i32 = jnp.int32
    return (out["status"].astype(i32) + 4 * (out["forward"].astype(i32) + 2)
            + 16 * (out["strafe"].astype(i32) + 2) + 64 * (out["attack"].astype(i32) + 2)
            + 256 * out["look_at_enemy"].astype(i32))


def consume_outputs(acc, out):
    """Accumulate the status/command checksum per world (status and command consumed)."""
    return acc * 3 + _fold(out)


def consume_with_trace(acc, out):
    """As consume_outputs, plus every node's ticked flag and status folded in per world."""
    import jax.numpy as jnp

    n = out["trace_status"].shape[-1]
    weights = jnp.arange(1, n + 1, dtype=jnp.int32)
    trace = (out["trace_ticked"].astype(jnp.int32) + 4 * out["trace_status"].astype(jnp.int32))
    return acc * 3 + _fold(out) + (trace * weights).sum(axis=-1)


def consume_with_words(acc, out):
    """As consume_outputs, plus every word of the packed trace folded in per world."""
    import jax
    import jax.numpy as jnp

    words = jax.lax.bitcast_convert_type(out["trace_words"], jnp.int32)
    flat = words.reshape(words.shape[0], -1)
    weights = jnp.arange(1, flat.shape[-1] + 1, dtype=jnp.int32)
    return acc * 3 + _fold(out) + (flat * weights).sum(axis=-1)


def zero_acc(batch: int):
    import jax.numpy as jnp

    return jnp.zeros((batch,), jnp.int32)


# ----------------------------------------------------------------------------- jaxbt variants
def compile_figure13():
    import jaxbt
    from sims import commands
    from train.thesis.exp1 import figure13
    from train.thesis.leaves import figure13_obs

    return jaxbt.compile(figure13(IN_RANGE, SAFE), obs=figure13_obs(), command=commands.noop())


def jaxbt_batched_tick(bt, batch: int, full_trace: bool, words: bool = False):
    """vmap of the compiled tick over worlds, returning status and command (and the trace, as
    per-node arrays or, with `words`, packed)."""
    import jax

    tick = jax.vmap(bt.tick, in_axes=(None, 0, 0, 0))

    def batched(state, obs_t, key):
        out = tick({}, state, obs_t, jax.random.split(key, batch))
        res = {"status": out.status, **{k: out.command[k] for k in OUTPUTS[1:]}}
        if words:
            res["trace_words"] = out.trace.words
        elif full_trace:
            res["trace_ticked"] = out.trace.ticked
            res["trace_status"] = out.trace.status
        return out.state, res

    return batched


def init_states(bt, batch: int):
    import jax

    return jax.vmap(bt.init)(jax.random.split(jax.random.key(0), batch))


def fused_batched_tick(state, obs_t, key):
    return state, figure13_fused(obs_t)


def collect_jax(batched_tick, state, obs):
    """Per-tick outputs (for the agreement check), as (T, B) arrays."""
    import jax

    def body(state, obs_t):
        state, out = batched_tick(state, obs_t, jax.random.key(1))
        return state, {k: out[k] for k in OUTPUTS}

    _, ys = jax.jit(lambda s, o: jax.lax.scan(body, s, o))(state, obs)
    return {k: np.asarray(v) for k, v in ys.items()}


# ----------------------------------------------------------------------------- generated trees
GEN_FEATURES = 16


def generated_obs(key, batch: int):
    """Random observations for generated trees: x, 16 uniform features per world."""
    import jax

    return {"x": jax.random.uniform(key, (batch, GEN_FEATURES))}


def generated_tree(n_nodes: int, seed: int):
    """A random tree of exactly n_nodes whose every leaf depends on the observation (so XLA
    cannot fold branches away): conditions x[j] < t, actions writing a command field with a
    status chosen by x[j] (SUCCESS, FAILURE or RUNNING)."""
    import jax.numpy as jnp

    from jaxbt import (
        FAILURE,
        RUNNING,
        SUCCESS,
        Action,
        Condition,
        Fallback,
        Inverter,
        Parallel,
        act,
    )
    from jaxbt import Sequence as Seq

    rng = np.random.default_rng(seed)
    counter = iter(range(10**9))

    def leaf():
        i, j = next(counter), int(rng.integers(GEN_FEATURES))
        if rng.random() < 0.5:
            t = float(rng.uniform(0.2, 0.8))
            return Condition(f"x{j}<{t:.2f}#{i}", lambda o, b, j=j, t=t: o["x"][j] < t)
        field = ("forward", "strafe", "attack")[rng.integers(3)]
        value = int(rng.integers(-1, 2)) if field != "attack" else int(rng.integers(0, 2))
        lo, hi = sorted(rng.uniform(0.0, 1.0, 2).tolist())

        def fn(o, b, j=j, lo=lo, hi=hi, f=field, v=value):
            x = o["x"][j]
            return act(jnp.where(x < lo, SUCCESS, jnp.where(x < hi, FAILURE, RUNNING)),
                       **{f: v})

        return Action(f"{field}={value}#{i}", fn)

    def build(n):
        if n == 1:
            return leaf()
        if n == 2 or rng.random() < 0.1:
            return Inverter(build(n - 1))
        k = int(min(rng.integers(2, 6), n - 1))
        cuts = np.sort(rng.choice(np.arange(1, n - 1), size=k - 1, replace=False))
        sizes = np.diff(np.concatenate([[0], cuts, [n - 1]])).astype(int)
        kids = [build(int(s)) for s in sizes]
        r = rng.random()
        if r < 0.4:
            return Seq(kids, memory=bool(rng.random() < 0.3))
        if r < 0.8:
            return Fallback(kids, memory=bool(rng.random() < 0.3))
        return Parallel(kids, threshold=int(rng.integers(1, len(kids) + 1)))

    return build(n_nodes)


def count_nodes(node) -> int:
    return 1 + sum(count_nodes(c) for c in node.children)


# ----------------------------------------------------------------------------- measurement
def check_agreement(bt) -> None:
    """Every variant gives the same status and command on a shared random sample."""
    import jax.numpy as jnp

    obs = random_obs_numpy(np.random.default_rng(1), (6, 48))
    expected = run_plain(obs)
    jobs = {k: jnp.asarray(v) for k, v in obs.items()}
    got = {
        "py_trees": run_py_trees(obs),
        "numpy": figure13_numpy(obs),
        "fused_jax": collect_jax(fused_batched_tick, None, jobs),
        "jaxbt": collect_jax(jaxbt_batched_tick(bt, 48, False), init_states(bt, 48), jobs),
    }
    for variant, out in got.items():
        for k in OUTPUTS:
            if not np.array_equal(np.asarray(out[k]).astype(np.int32), expected[k]):
                raise AssertionError(f"{variant} disagrees with plain Python on {k!r}")


def run_numpy(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Tick by tick with numpy, folding outputs into a per-world checksum like the jax variants."""
    T, B = obs["enemy_close"].shape
    acc = np.zeros(B, np.int32)
    for t in range(T):
        out = figure13_numpy({k: v[t] for k, v in obs.items()})
        acc = acc * 3 + (out["status"] + 4 * (out["forward"] + 2) + 16 * (out["strafe"] + 2)
                         + 64 * (out["attack"] + 2) + 256 * out["look_at_enemy"])
    return acc


def jax_runner(batched_tick, batch: int, ticks: int, state, full_trace: bool = False,
               store_trace: bool = False, obs_fn=None, words: bool = False):
    """A jitted scan over pre-generated obs; returns (XLA compile seconds, a thunk running it)."""
    import jax

    from train.thesis.leaves import random_figure13_obs

    obs_fn = obs_fn or random_figure13_obs
    obs = jax.jit(lambda k: jax.vmap(lambda kk: obs_fn(kk, batch))(
        jax.random.split(k, ticks)))(jax.random.key(3))
    acc = zero_acc(batch)
    consume = (consume_with_words if words and not store_trace else
                consume_with_trace if full_trace else consume_outputs)
    run = scan_runner(batched_tick, consume, store_trace)
    key = jax.random.key(4)
    start = time.perf_counter()
    compiled = run.lower(key, state, acc, obs).compile()
    compile_s = time.perf_counter() - start
    jax.block_until_ready(compiled(key, state, acc, obs))
    return compile_s, lambda: jax.block_until_ready(compiled(key, state, acc, obs))


def jax_ticks_for(batch: int, quick: bool) -> int:
    """Ticks per timed scan: about 2^20 (quick) or 2^22 agent-ticks, 64 to 4000 ticks."""
    budget = 2**20 if quick else 2**22
    return int(min(max(budget // batch, 64), 2000 if quick else 4000))


def calibrated(thunk, min_s: float):
    """`thunk` repeated enough times that one call lasts at least min_s, and the repeat count.

    A sample of a millisecond or two is at the mercy of the scheduler on a shared machine (and
    of XLA's thread pool waking up after host work): samples this long average that out."""
    start = time.perf_counter()
    thunk()
    reps = max(1, int(np.ceil(min_s / max(time.perf_counter() - start, 1e-6))))

    def run():
        for _ in range(reps):
            thunk()

    return run, reps


def interleaved_times(thunks: dict, rounds: int, min_s: float) -> dict[str, np.ndarray]:
    """Seconds per call of every variant, once per round, round after round, so that a busy
    machine slows all variants alike instead of whichever ran at the wrong time."""
    runs = {k: calibrated(t, min_s) for k, t in thunks.items()}
    times: dict[str, list[float]] = {k: [] for k in thunks}
    order = np.random.default_rng(0)
    for _ in range(rounds):
        # A new order each round, and one untimed call before each sample: in a fixed order the
        # variant right after the host ones (py_trees, plain Python) ran slower from about 4096
        # worlds on, where XLA splits each tick's kernel over its threads (the old "cliff").
        for name in order.permutation(list(runs)):
            run, reps = runs[name]
            thunks[name]()
            start = time.perf_counter()
            run()
            times[name].append((time.perf_counter() - start) / reps)
    return {k: np.asarray(v) for k, v in times.items()}


def paired_ratio(times: dict[str, np.ndarray], work: dict, a: str, b: str) -> tuple:
    """Rate of a over rate of b per round: (median, lowest, highest)."""
    r = (work[a] / times[a]) / (work[b] / times[b])
    return float(np.median(r)), float(r.min()), float(r.max())


TRACE_VARIANTS = ("jaxbt", "jaxbt_full_trace", "jaxbt_trace_words", "jaxbt_trace_stored",
                  "jaxbt_words_stored")
"""The jaxbt variants compared with the hand-fused version round by round."""


def bench_figure13(batches, quick: bool) -> tuple[dict, dict]:
    bt = compile_figure13()
    check_agreement(bt)
    rounds, min_s = (5, 0.03) if quick else (9, 0.1)
    table: dict[int, dict[str, float]] = {}
    spread: dict[int, dict[str, tuple]] = {}
    for B in batches:
        T = jax_ticks_for(B, quick)
        jax_variants = {
            "jaxbt": (jaxbt_batched_tick(bt, B, False), init_states(bt, B), {}),
            "jaxbt_full_trace": (jaxbt_batched_tick(bt, B, True), init_states(bt, B),
                                 {"full_trace": True}),
            "jaxbt_trace_words": (jaxbt_batched_tick(bt, B, True, words=True),
                                  init_states(bt, B), {"words": True}),
            "jaxbt_trace_stored": (jaxbt_batched_tick(bt, B, True), init_states(bt, B),
                                   {"store_trace": True}),
            "jaxbt_words_stored": (jaxbt_batched_tick(bt, B, True, words=True),
                                   init_states(bt, B), {"store_trace": True, "words": True}),
            "fused_jax": (fused_batched_tick, None, {}),
        }
        thunks, work = {}, {}
        for name, (tick, state, kw) in jax_variants.items():
            thunks[name] = jax_runner(tick, B, T, state, **kw)[1]
            work[name] = T * B
        host = {
            "numpy": (run_numpy, B, max(2**16 // B, 2) if quick else max(2**18 // B, 4)),
            "plain_python": (run_plain, min(B, 2048), 2 if quick else 8),
            "py_trees": (run_py_trees, min(B, 128), 4 if quick else 16),
        }
        for name, (run, b, t) in host.items():
            obs = random_obs_numpy(np.random.default_rng(2), (t, b))
            thunks[name] = lambda run=run, obs=obs: run(obs)
            work[name] = t * b
        times = interleaved_times(thunks, rounds, min_s)
        row = {k: work[k] / float(np.median(v)) for k, v in times.items()}
        table[B] = row
        spread[B] = {name: paired_ratio(times, work, name, "fused_jax")
                     for name in TRACE_VARIANTS}
        ratios = "  ".join(f"{k}/fused={m:.2f} [{lo:.2f}, {hi:.2f}]"
                           for k, (m, lo, hi) in spread[B].items())
        print(f"B={B:6d} " + "  ".join(f"{k}={v:.3g}" for k, v in row.items()) + "\n         "
              + ratios, flush=True)
    return table, spread


def measure_generated(n: int, batch: int, ticks: int) -> dict[str, float]:
    """Compile time (jaxbt.compile, then XLA) and tick time of one generated tree."""
    import jaxbt
    from sims import commands

    tree = generated_tree(n, seed=n)
    assert count_nodes(tree) == n
    start = time.perf_counter()
    example = {"x": np.zeros(GEN_FEATURES, np.float32)}
    bt = jaxbt.compile(tree, obs=example, command=commands.noop())
    build_s = time.perf_counter() - start
    xla_s, thunk = jax_runner(jaxbt_batched_tick(bt, batch, False), batch, ticks,
                              init_states(bt, batch), obs_fn=generated_obs)
    tick_s = _report.median_seconds(thunk, 3) / ticks
    return {"build_s": build_s, "compile_s": build_s + xla_s, "tick_s": tick_s,
            "ns_per_node_world": tick_s / n / batch * 1e9, "agent_ticks_per_s": batch / tick_s}


def bench_generated(sizes, quick: bool, batch: int, limit_s: float) -> dict[int, dict]:
    """measure_generated per size, each in a child process with a time limit (XLA's compile
    time of large trees can run away); a size past the limit is reported as timed out."""
    import json
    import os
    import subprocess

    out: dict[int, dict] = {}
    ticks = 32 if quick else 128
    for n in sizes:
        cmd = [sys.executable, __file__, "--generated", str(n), "--batch", str(batch),
               "--ticks", str(ticks)]
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=limit_s,
                                  env=os.environ.copy(), check=True)
            out[n] = json.loads(done.stdout.strip().splitlines()[-1])
            g = out[n]
            print(f"n={n:5d} build={g['build_s']:.3f}s build+xla={g['compile_s']:.2f}s "
                  f"tick={g['tick_s'] * 1e6:.1f}us ({g['ns_per_node_world']:.2f} ns per "
                  f"node-world) at B={batch}", flush=True)
        except subprocess.TimeoutExpired:
            out[n] = {"timed_out_after_s": limit_s}
            print(f"n={n:5d} did not compile and tick within {limit_s:.0f} s", flush=True)
    return out


# ----------------------------------------------------------------------------- report
def markdown(table, spread, generated, batch: int, gen_batch: int) -> str:
    cols = [*TRACE_VARIANTS, "fused_jax", "numpy", "plain_python", "py_trees"]
    lines = ["## Tick throughput: the Figure 13 tree", "",
             "Agent-ticks per second (median of interleaved rounds); jax variants run jit + "
             "`lax.scan` over pre-generated random observations, folding status and command "
             "into a per-world checksum each tick; `jaxbt_full_trace` also folds in every "
             "node's ticked flag and status, `jaxbt_trace_words` the same trace packed "
             "(`Trace.words`, three bitsets), `jaxbt_trace_stored` returns the (T, B, n) "
             "trace and `jaxbt_words_stored` the (T, B, 3, words) packed one.",
             "",
             "| worlds | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for B, row in table.items():
        lines.append(f"| {B} | " + " | ".join(f"{row[c]:.3g}" for c in cols) + " |")
    r = table[batch]
    lines += ["", f"At {batch} worlds: jaxbt / py_trees = {r['jaxbt'] / r['py_trees']:.0f}x "
              f"(target >= 5000x), jaxbt / numpy = {r['jaxbt'] / r['numpy']:.2f}x (target >= 3x), "
              f"jaxbt / fused jax = {r['jaxbt'] / r['fused_jax']:.2f}x (target >= 0.7x); "
              f"with the whole trace: {r['jaxbt_full_trace'] / r['fused_jax']:.2f}x fused as "
              f"per-node arrays, {r['jaxbt_trace_words'] / r['fused_jax']:.2f}x as packed "
              "words.", "",
              "Against the hand-fused version, per round (each round times every variant "
              "once, in a new random order; median [lowest, highest] over the rounds):", "",
              "| worlds | jaxbt / fused | full trace / fused | trace words / fused "
              "| trace stored / fused | words stored / fused |",
              "|---|---|---|---|---|---|"]
    for B, row in spread.items():
        lines.append(f"| {B} | " + " | ".join(
            "{:.2f} [{:.2f}, {:.2f}]".format(*row[k])
            for k in TRACE_VARIANTS) + " |")
    if hasattr(os, "getloadavg"):
        lines += ["", f"Load average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} "
                  "cores (the rounds' spread is the machine's)."]
    lines += ["",
              "Generated trees (random composites, decorators and leaves over the same "
              "observation):", "",
              f"| nodes | jaxbt.compile s | + XLA compile s | tick us ({gen_batch} worlds) "
              "| ns per node-world |",
              "|---|---|---|---|---|"]
    for n, g in generated.items():
        if "timed_out_after_s" in g:
            lines.append(f"| {n} | timed out after {g['timed_out_after_s']:.0f} s | | | |")
            continue
        lines.append(f"| {n} | {g['build_s']:.3f} | {g['compile_s']:.2f} | "
                     f"{g['tick_s'] * 1e6:.1f} | {g['ns_per_node_world']:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="a reduced run, under a minute")
    parser.add_argument("--generated", type=int, help=argparse.SUPPRESS)  # child process mode
    parser.add_argument("--batch", type=int, default=1024, help=argparse.SUPPRESS)
    parser.add_argument("--ticks", type=int, default=128, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.generated:
        import json

        print(json.dumps(measure_generated(args.generated, args.batch, args.ticks)))
        return
    batch = 4096
    batches = (1, 256, 4096, 16384)
    table, spread = bench_figure13(batches, args.quick)
    gen_batch = 256 if args.quick else 1024
    generated = bench_generated((10, 100, 1000) if args.quick else (10, 30, 100, 300, 1000),
                                args.quick, gen_batch, 180.0 if args.quick else 600.0)
    r = table[batch]
    ratios = {"vs_py_trees": r["jaxbt"] / r["py_trees"], "vs_numpy": r["jaxbt"] / r["numpy"],
              "vs_fused_jax": r["jaxbt"] / r["fused_jax"],
              "full_trace_vs_fused_jax": r["jaxbt_full_trace"] / r["fused_jax"],
              "trace_words_vs_fused_jax": r["jaxbt_trace_words"] / r["fused_jax"]}
    print("ratios at 4096 worlds: " + ", ".join(f"{k}={v:.3g}" for k, v in ratios.items()))
    _report.write_section("tick", markdown(table, spread, generated, batch, gen_batch))
    _report.emit({
        "bench": "tick", "batch": batch,
        "agent_ticks_per_s": {k: r[k] for k in ("jaxbt", "py_trees", "plain_python", "numpy",
                                                "fused_jax", "jaxbt_full_trace",
                                                "jaxbt_trace_words")},
        "compile_s": {str(n): generated[n].get("compile_s") for n in (100, 1000)},
        "ratios": ratios,
        "per_batch": {str(B): row for B, row in table.items()},
        "vs_fused_per_round": {str(B): row for B, row in spread.items()},
        "generated": {str(n): g for n, g in generated.items()},
        "quick": args.quick,
    })


if __name__ == "__main__":
    main()

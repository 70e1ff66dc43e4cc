"""CPU-time profile of the subsystems of `sims.step` and `sims.observe` at one batch size.

Each part runs T times inside one jitted `lax.scan` of `vmap(part)`; its outputs feed back into
the carried worlds (a tiny nudge of the agent's position), so XLA cannot hoist it out of the loop.
Timing is process CPU time (the machine is shared: wall time mixes in other jobs' load); parts
are timed in interleaved rounds and the median per part is quoted, minus the median of an empty
scan (the carry alone). Also: the cost of one grid gather per world and of a whole-grid pass.

    python benchmarks/sim_profile.py [--scenario skeleton_arena] [--batch 4096] [--steps 20]
    python benchmarks/sim_profile.py --kernels 25   # the step's slowest XLA kernels instead

`--kernels N` traces the scanned step with `jax.profiler` and lists the N kernels (fusions,
copies, the eye ray's while loop) with the most wall time per step, and the kernels per step:
a guide to which fusion to split, not a timing (the trace's wall time includes other load).
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import importlib
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import sims  # noqa: E402
from sims import arrows as arrows_lib  # noqa: E402
from sims import blocks  # noqa: E402
from sims import mobs as mobs_lib  # noqa: E402
from sims.agent import apply_settings, apply_turning, walk  # noqa: E402
from sims.noise import tick_uniform  # noqa: E402

step_lib = importlib.import_module("sims.step")  # the package exports the function `step`
obs_lib = importlib.import_module("sims.observe")
from sim import random_commands  # noqa: E402  (the same command mix as benchmarks/sim.py)


def _checksum(tree: Any) -> jax.Array:
    """A float32 scalar that depends on every leaf (keeps outputs alive)."""
    total = jnp.float32(0.0)
    for leaf in jax.tree.leaves(tree):
        if jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key):
            continue
        total = total + jnp.sum(leaf.astype(jnp.float32))
    return total


def scan_part(part: Callable, n: int, steps: int, params: Any, returns_world: bool) -> Callable:
    """jit(worlds, key) -> worlds after `steps` scan iterations of vmap(part)(world, command)."""

    def one(world, cmd):
        out = part(world, cmd, params)
        if returns_world:
            return out
        nudge = 1e-12 * _checksum(out)
        agent = world.agent
        return world.replace(agent=agent.replace(pos=agent.pos + nudge))

    def run(worlds, key):
        def body(worlds, k):
            cmd = random_commands(k, n)
            return jax.vmap(one)(worlds, cmd), None

        return jax.lax.scan(body, worlds, jax.random.split(key, steps))[0]

    return jax.jit(run)


def parts() -> dict[str, tuple[Callable, bool]]:
    """name -> (part(world, command, params), whether it returns a world)."""
    box = step_lib.agent_box

    def turning(w, c, p):
        a = apply_settings(w.agent, c)
        return apply_turning(a, c, p, mobs_lib.centre(w.mobs)[0], w.mobs.alive[0],
                             step_lib.target_point(w, p))

    return {
        "empty (carry + commands)": (lambda w, c, p: w, True),
        "step (whole)": (lambda w, c, p: sims.step(w, c, p), True),
        "observe (whole)": (lambda w, c, p: sims.observe(w, p), False),
        "step + observe": (lambda w, c, p: (lambda s: s.replace(agent=s.agent.replace(
            pos=s.agent.pos + 1e-12 * _checksum(sims.observe(s, p)))))(sims.step(w, c, p)), True),
        "observe: surroundings": (lambda w, c, p: obs_lib.surroundings(w), False),
        "observe: blocked": (lambda w, c, p: obs_lib.blocked(w, obs_lib.surroundings(w)), False),
        "settings + turning": (turning, False),
        "eye ray (look)": (lambda w, c, p: step_lib.look(w, w.agent, p), False),
        "melee": (lambda w, c, p: step_lib._melee(w, w.agent, jnp.zeros(w.mobs.alive.shape),
                                                  p)[:3], False),
        "agent motion (walk)": (lambda w, c, p: walk(w.columns, w.agent, c, p), False),
        "placement test": (lambda w, c, p: blocks.placement(
            w.grid, w.agent, w.aim, c["place"], box(w.agent), mobs_lib.boxes(w.mobs),
            w.mobs.alive), False),
        "dropped items": (lambda w, c, p: blocks.update_drops(w.columns, w.grid.shape[1], w.drops,
                                                   w.agent), False),
        "mobs": (lambda w, c, p: mobs_lib.act(w.columns, w.grid.shape[1], w.mobs, w.agent.pos,
                                              w.tick, p), False),
        "arrows": (lambda w, c, p: arrows_lib.fly(w.columns, w.grid.shape[1], w.arrows,
                                                  *box(w.agent), p), False),
        "per-tick noise (tick_uniform)": (lambda w, c, p: tick_uniform(  # tick moves with pos
            w.key, w.tick + (1e6 * w.agent.pos[0]).astype(jnp.int32), 4), False),
        "one grid gather": (lambda w, c, p: w.grid.reshape(-1)[
            jnp.clip(jnp.floor(w.agent.pos[0]).astype(jnp.int32), 0, 20)], False),
        "whole-grid pass (sum)": (lambda w, c, p: jnp.sum(w.grid.astype(jnp.int32)), False),
    }


def kernel_trace(run: Callable, worlds: Any, steps: int, top: int) -> None:
    """Print the `top` kernels by wall time per step in a `jax.profiler` trace of `run`."""
    jax.block_until_ready(run(worlds, jax.random.key(5)))
    calls = 3
    with tempfile.TemporaryDirectory() as trace_dir:
        with jax.profiler.trace(trace_dir, create_perfetto_trace=True):
            for r in range(calls):
                worlds = jax.block_until_ready(run(worlds, jax.random.key(6 + r)))
        path = glob.glob(f"{trace_dir}/**/perfetto_trace.json.gz", recursive=True)[0]
        with gzip.open(path) as f:
            trace = json.load(f)
    events = trace["traceEvents"] if isinstance(trace, dict) else trace
    total: collections.Counter = collections.Counter()
    count: collections.Counter = collections.Counter()
    host = ("$", "Thunk", "Pjit", "Common", "Slinky")  # Python frames and executor spans
    for e in events:
        if e.get("ph") == "X" and not e["name"].startswith(host):
            total[e["name"]] += e["dur"]
            count[e["name"]] += 1
    per = calls * steps
    print(f"\nkernel events per step {sum(count.values()) / per:.0f}, their wall time "
          f"{sum(total.values()) / per / 1e3:.2f} ms per step (nested loops count twice)")
    for name, us in total.most_common(top):
        print(f"  {us / per:9.1f} us  x{count[name] / per:5.1f}  {name}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="skeleton_arena")
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--only", nargs="*", help="names (substrings) of the parts to time")
    ap.add_argument("--kernels", type=int, metavar="N", help="list the step's N slowest kernels")
    args = ap.parse_args()
    n, steps = args.batch, args.steps
    params, static = sims.make_scenario(args.scenario)
    pool = jax.jit(lambda k: sims.make_pool(k, params, static, 256))(jax.random.key(0))
    worlds = jax.tree.map(lambda a: a[jnp.arange(n) % 256], pool)
    worlds = worlds.replace(key=jax.random.split(jax.random.key(1), n))
    warm = scan_part(lambda w, c, p: sims.step(w, c, p), n, 30, params, True)
    worlds = jax.block_until_ready(warm(worlds, jax.random.key(2)))  # arrows in flight

    if args.kernels:
        step_run = scan_part(lambda w, c, p: sims.step(w, c, p), n, steps, params, True)
        kernel_trace(step_run, worlds, steps, args.kernels)
        return
    chosen = {k: v for k, v in parts().items()
              if not args.only or k.startswith("empty") or any(s in k for s in args.only)}
    runs = {}
    for name, (fn, returns_world) in chosen.items():
        t0 = time.process_time()
        runs[name] = scan_part(fn, n, steps, params, returns_world)
        jax.block_until_ready(runs[name](worlds, jax.random.key(3)))
        print(f"  compiled {name} ({time.process_time() - t0:.1f} s CPU)", flush=True)
    times: dict[str, list[float]] = {k: [] for k in runs}
    for r in range(args.rounds):
        for name, run in runs.items():
            t0 = time.process_time()
            jax.block_until_ready(run(worlds, jax.random.key(4 + r)))
            times[name].append((time.process_time() - t0) / steps)
    base = statistics.median(times["empty (carry + commands)"])
    print(f"\n{args.scenario} at {n} worlds, {steps} scanned steps, CPU time per step "
          f"(median of {args.rounds}; 'net' subtracts the empty scan, {1e3 * base:.2f} ms)")
    for name, ts in times.items():
        med = statistics.median(ts)
        net = max(med - base, 1e-9)
        print(f"  {name:36s} {1e3 * med:8.2f} ms  net {1e3 * net:8.2f} ms "
              f"{n / net:>14,.0f} world-steps per CPU-s")


if __name__ == "__main__":
    main()

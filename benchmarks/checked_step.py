"""Cost of `sims.step(..., checked=True)` against the fast step: a 4096-world vmapped, jitted
step scanned over a few ticks, both ways in one process, runs interleaved, medians printed."""

from __future__ import annotations

import argparse
import statistics
import time

import jax

import sims
from sims import commands


def make_run(params, static, worlds: int, ticks: int, checked: bool):
    """A jitted (worlds, commands) -> worlds over `ticks` steps of one command batch."""
    step = jax.vmap(lambda w, c: sims.step(w, c, params, checked=checked))

    @jax.jit
    def run(world, cmd):
        return jax.lax.scan(lambda w, _: (step(w, cmd), None), world, None, length=ticks)[0]

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--worlds", type=int, default=4096)
    ap.add_argument("--ticks", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    params, static = sims.make_scenario("skeleton_arena")
    keys = jax.random.split(jax.random.key(0), args.worlds)
    world = jax.jit(jax.vmap(lambda k: sims.reset(k, params, static)))(keys)
    cmd = jax.vmap(lambda k: commands.make(
        forward=jax.random.randint(k, (), -2, 2), turn=jax.random.normal(k) * 20.0,
        attack=1))(keys)
    runs = {c: make_run(params, static, args.worlds, args.ticks, c) for c in (False, True)}
    for run in runs.values():
        jax.block_until_ready(run(world, cmd))  # compile
    times = {False: [], True: []}
    for _ in range(args.repeats):
        for checked, run in runs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(run(world, cmd))
            times[checked].append((time.perf_counter() - t0) / args.ticks)
    for checked in (False, True):
        ms = statistics.median(times[checked]) * 1e3
        runs_ms = [round(t * 1e3, 3) for t in times[checked]]
        print(f"checked={checked!s:5}: median {ms:.3f} ms a step at {args.worlds} worlds "
              f"({args.worlds / ms * 1e3:,.0f} world-steps/s); runs {runs_ms}")
    fast, slow = (statistics.median(times[c]) for c in (False, True))
    print(f"checked / fast = {slow / fast:.3f}")


if __name__ == "__main__":
    main()

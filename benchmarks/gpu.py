"""A prepared accelerator benchmark: tick, simulator step and tree-training throughput at 4096 to
65536 worlds on one device, in a few minutes; run it whenever a GPU is lent and keep its section
in BENCHMARKS.md with the card's name.

- tick: Figure 13's compiled tree ticking N worlds (observations from skeleton_arena worlds;
  each tick gets a fresh key), world-ticks per second;
- step: skeleton_arena's `sims.step` over N worlds under the noop command, world-steps per
  second (worlds tiled from a pool of generated ones);
- train: Experiment 1's DQN 5 obs row training at N worlds (tree tick + step + reward + DQN
  update), training ticks per second.

Medians with min and max over repeats, compilation excluded. `--quick` runs tiny sizes, so the
script can be checked on a CPU; the figures are only written to BENCHMARKS.md on a GPU (or
with --write).

    python benchmarks/gpu.py [--quick] [--sizes 4096 16384 65536] [--write]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".cache" / "jax"))

import _report  # noqa: E402
import jax  # noqa: E402

SIZES = (4096, 16384, 65536)
QUICK_SIZES = (64, 128)
TICKS = 32  # per timed call of tick and step
POOL = 256


def log(message: str) -> None:
    print(f"[gpu] {message}", file=sys.stderr, flush=True)


def timed(fn, repeats: int) -> list[float]:
    """Seconds of `repeats` calls of `fn` (which blocks), after one warm-up call."""
    fn()
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def tiled_worlds(n: int):
    """(obs, state) of n skeleton_arena worlds, tiled from `POOL` generated ones."""
    from train.envs.worlds import SimWorlds

    env = SimWorlds("skeleton_arena")
    pool = jax.jit(lambda k: env.make_pool(k, min(POOL, n)))(jax.random.key(0))
    idx = jax.numpy.arange(n) % min(POOL, n)
    return env, jax.tree.map(lambda a: a[idx], pool.obs), jax.tree.map(lambda a: a[idx],
                                                                       pool.state)


def bench_tick(n: int, repeats: int) -> list[float]:
    import jaxbt
    from train.thesis.exp1 import figure13

    env, obs, _ = tiled_worlds(n)
    bt = jaxbt.compile(figure13(), obs=jax.tree.map(lambda a: a[0], obs), command=env.command)
    tick = jax.vmap(bt.tick, in_axes=(None, 0, 0, 0))

    @jax.jit
    def run(state, key):
        def body(state, k):
            out = tick({}, state, obs, jax.random.split(k, n))
            return out.state, out.status

        return jax.lax.scan(body, state, jax.random.split(key, TICKS))

    state = jax.vmap(bt.init)(jax.random.split(jax.random.key(1), n))
    return [n * TICKS / s for s in timed(lambda: jax.block_until_ready(
        run(state, jax.random.key(2))), repeats)]


def bench_step(n: int, repeats: int) -> list[float]:
    env, _, worlds = tiled_worlds(n)
    command = {k: jax.numpy.broadcast_to(v, (n,) + jax.numpy.shape(v))
               for k, v in env.command.items()}
    step = jax.vmap(env.step)

    @jax.jit
    def run(worlds, key):
        def body(worlds, k):
            out = step(jax.random.split(k, n), worlds, command)
            return out[1], out[2]

        return jax.lax.scan(body, worlds, jax.random.split(key, TICKS))

    return [n * TICKS / s for s in timed(lambda: jax.block_until_ready(
        run(worlds, jax.random.key(3))), repeats)]


def bench_train(n: int, repeats: int) -> list[float]:
    from train.nodes.trainer import make_tree_trainer
    from train.thesis import exp1 as ex
    from train.thesis.arenas import exp1_worlds
    from train.thesis.budgets import replace_budget

    budget = replace_budget("quick", num_worlds=n, pool_size=min(POOL, n), updates_per_call=4,
                            total_steps=n * 8 * 4 * 64)
    trainer = make_tree_trainer(ex.learning_setup(ex.configuration("DQN 5 obs"), budget,
                                                  exp1_worlds()))
    update = jax.jit(trainer.update)
    box = [jax.jit(trainer.init)(jax.random.key(4))]

    def chunk():
        box[0], metrics = update(box[0])
        jax.block_until_ready(metrics)

    cfg = trainer.config
    return [cfg.num_worlds * cfg.rollout_steps * cfg.updates_per_call / s
            for s in timed(chunk, repeats)]


BENCHES = {"tick": bench_tick, "step": bench_step, "train": bench_train}


def markdown(results: dict, device: str) -> str:
    sizes = sorted({n for per in results.values() for n in per})
    head = "| | " + " | ".join(f"{n:,} worlds" for n in sizes) + " |"
    rows = [head, "|---|" + "---|" * len(sizes)]
    for name, per in results.items():
        cells = []
        for n in sizes:
            r = per.get(n)
            cells.append("-" if r is None else
                         f"{statistics.median(r):,.0f} ({min(r):,.0f} - {max(r):,.0f})")
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join([
        f"## On an accelerator: {device} (`benchmarks/gpu.py`)",
        "",
        "World-ticks (tick), world-steps (step) and training ticks (train: the DQN 5 obs row) "
        "per second on one device, median (min - max) over repeats, compilation excluded.",
        "",
        *rows,
    ])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"sizes {QUICK_SIZES}, 2 repeats")
    ap.add_argument("--sizes", type=int, nargs="*", default=None)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--only", nargs="*", choices=tuple(BENCHES), default=None)
    ap.add_argument("--write", action="store_true", help="write BENCHMARKS.md even on a CPU")
    args = ap.parse_args()
    sizes = args.sizes or (QUICK_SIZES if args.quick else SIZES)
    repeats = args.repeats or (2 if args.quick else 5)
    dev = jax.devices()[0]
    device = f"{dev.platform} {dev.device_kind}"
    log(f"device: {device}, sizes {list(sizes)}")
    results: dict[str, dict[int, list[float]]] = {}
    for name in args.only or BENCHES:
        results[name] = {}
        for n in sizes:
            start = time.perf_counter()
            try:
                results[name][n] = BENCHES[name](n, repeats)
            except Exception as err:  # noqa: BLE001 - e.g. out of device memory at this size
                log(f"{name} at {n}: failed ({type(err).__name__}: {str(err)[:200]})")
                continue
            log(f"{name} at {n}: {statistics.median(results[name][n]):,.0f}/s "
                f"({time.perf_counter() - start:.0f} s with compiling)")
    if dev.platform != "cpu" or args.write:
        _report.write_section("gpu", markdown(results, device))
    _report.emit({"bench": "gpu", "device": device,
                  "per_s": {name: {str(n): round(statistics.median(r), 1)
                                   for n, r in per.items()} for name, per in results.items()}})


if __name__ == "__main__":
    main()

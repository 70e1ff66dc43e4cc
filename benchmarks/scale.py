"""Training past one device: tree-training ticks per second on 1 device, 2 devices (one process,
the host's CPU split into 2 XLA devices) and 2 processes of 1 device each (jax.distributed on
127.0.0.1, collectives over gloo), through `train.io.distributed` (worlds split, the rest
replicated, gradients all-reduced by GSPMD).

The run is Experiment 1's "DQN 5 obs" row (its tree, arena and DQN, `train.thesis.exp1`): a
tick is one world's tree tick, simulator step and reward, plus the DQN update's share. 1dev and
2dev are timed in the same process in alternating rounds (one chunk of updates each), so load
from other work on the machine falls on both; 2proc runs afterwards in two fresh processes,
timed by process 0. Compilation is excluded (a warm-up chunk first).

    python benchmarks/scale.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))

WORKER = "--worker" in sys.argv
if not WORKER:  # the in-process part needs 2 CPU devices, fixed before JAX starts
    flags = [f for f in os.environ.get("XLA_FLAGS", "").split()
             if not f.startswith("--xla_force_host_platform_device_count")]
    os.environ["XLA_FLAGS"] = " ".join([*flags, "--xla_force_host_platform_device_count=2"])

import _report  # noqa: E402

QUICK = {"worlds": 256, "rounds": 5}
FULL = {"worlds": 1024, "rounds": 9}


def setup(worlds: int):
    """The DQN 5 obs row at `worlds` worlds, one update of 8 ticks per call."""
    from train.thesis import exp1 as ex
    from train.thesis.arenas import exp1_worlds
    from train.thesis.budgets import replace_budget

    budget = replace_budget("quick", num_worlds=worlds, pool_size=worlds, updates_per_call=1,
                            total_steps=worlds * 8 * 64)
    return ex.learning_setup(ex.configuration("DQN 5 obs"), budget, exp1_worlds())


def ticks_per_chunk(trainer) -> int:
    cfg = trainer.config
    return cfg.num_worlds * cfg.rollout_steps * cfg.updates_per_call


def chunk_timer(init, update, key):
    """A thunk that runs one chunk of updates (state carried across calls) and blocks."""
    import jax

    box = [init(key)]
    jax.block_until_ready(update(box[0]))  # compile and warm up

    def run() -> float:
        start = time.perf_counter()
        box[0], metrics = update(box[0])
        jax.block_until_ready((box[0], metrics))
        return time.perf_counter() - start

    return run


def in_process(worlds: int, rounds: int) -> dict[str, list[float]]:
    import jax

    from train.io import distributed
    from train.nodes.trainer import make_tree_trainer

    trainer = make_tree_trainer(setup(worlds))
    key = jax.random.key(0)
    runner = distributed.MeshTrainer(trainer, distributed.world_mesh(2), key)
    timers = {"1dev": chunk_timer(jax.jit(trainer.init), jax.jit(trainer.update), key),
              "2dev": chunk_timer(runner.init, runner.update, key)}
    n = ticks_per_chunk(trainer)
    rates: dict[str, list[float]] = {k: [] for k in timers}
    for _ in range(rounds):
        for name, run in timers.items():
            rates[name].append(n / run())
    return rates


def worker(process_id: int, port: str, worlds: int, rounds: int) -> None:
    """One of the two processes: the same run on the 2-process mesh; process 0 prints rates."""
    from train.io import distributed

    distributed.initialize(2, process_id, f"127.0.0.1:{port}")
    import jax

    from train.nodes.trainer import make_tree_trainer

    trainer = make_tree_trainer(setup(worlds))
    key = jax.random.key(0)
    runner = distributed.MeshTrainer(trainer, distributed.world_mesh(), key)
    run = chunk_timer(runner.init, runner.update, key)
    rates = [ticks_per_chunk(trainer) / run() for _ in range(rounds)]
    if process_id == 0:
        print(json.dumps({"2proc": rates}), flush=True)


def two_processes(worlds: int, rounds: int) -> list[float]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = str(s.getsockname()[1])
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env["XLA_FLAGS"] = " ".join(f for f in env.get("XLA_FLAGS", "").split()
                                if not f.startswith("--xla_force_host_platform_device_count"))
    procs = [subprocess.Popen([sys.executable, __file__, "--worker", str(i), port, str(worlds),
                               str(rounds)], env=env, stdout=subprocess.PIPE, text=True)
             for i in range(2)]
    try:
        out, _ = procs[0].communicate(timeout=900)
        procs[1].wait(timeout=60)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    if procs[0].returncode != 0:
        raise RuntimeError(f"the 2-process run failed (exit {procs[0].returncode})")
    return json.loads(out.strip().splitlines()[-1])["2proc"]


def markdown(rates: dict[str, list[float]], worlds: int, load: tuple[float, float]) -> str:
    ref = statistics.median(rates["1dev"])
    rows = ["| | ticks/s (median) | min - max | vs 1dev |", "|---|---|---|---|"]
    for name, r in rates.items():
        med = statistics.median(r)
        rows.append(f"| {name} | {med:,.0f} | {min(r):,.0f} - {max(r):,.0f} | "
                    f"{med / ref:.2f}x |")
    return "\n".join([
        "## Training past one device: 1 device, 2 devices, 2 processes (`benchmarks/scale.py`)",
        "",
        f"Experiment 1's DQN 5 obs row at {worlds} worlds (tree tick + simulator step + reward "
        f"+ DQN update per tick), training ticks per second over {len(rates['1dev'])} chunks "
        "of 8 ticks, compilation excluded. 1dev and 2dev ran in one process in alternating "
        "rounds (the host's 2 cores split into 2 XLA CPU devices for 2dev); 2proc ran "
        "afterwards as two processes of one CPU device each, collectives over gloo on "
        "127.0.0.1.",
        "",
        *rows,
        "",
        f"Load average (1 min) at the start and end: {load[0]:.2f}, {load[1]:.2f} "
        f"({os.cpu_count()} cores; other work shared the machine, so compare within a run).",
    ])


def main() -> None:
    if WORKER:
        i = sys.argv.index("--worker")
        pid, port, worlds, rounds = sys.argv[i + 1:i + 5]
        worker(int(pid), port, int(worlds), int(rounds))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"{QUICK['worlds']} worlds, "
                    f"{QUICK['rounds']} rounds")
    ap.add_argument("--no-write", action="store_true", help="do not update BENCHMARKS.md")
    args = ap.parse_args()
    size = QUICK if args.quick else FULL
    load0 = os.getloadavg()[0]
    rates = in_process(size["worlds"], size["rounds"])
    rates["2proc"] = two_processes(size["worlds"], size["rounds"])
    load1 = os.getloadavg()[0]
    for name, r in rates.items():
        print(f"  {name}: median {statistics.median(r):,.0f} ticks/s "
              f"(min {min(r):,.0f}, max {max(r):,.0f})", flush=True)
    if not args.no_write:
        _report.write_section("scale", markdown(rates, size["worlds"], (load0, load1)))
    _report.emit({"bench": "scale", "worlds": size["worlds"],
                  "ticks_per_s": {k: round(statistics.median(v), 1) for k, v in rates.items()},
                  "spread": {k: [round(min(v), 1), round(max(v), 1)] for k, v in rates.items()}})


if __name__ == "__main__":
    main()

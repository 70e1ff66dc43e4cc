"""Time to the first result: XLA compile seconds of the main programs, `jaxbt demo`'s time to
its first training update and the cold time to return 475 on CartPole, each in a fresh process
with an empty persistent compilation cache.

Programs: the tree-training chunk of Experiment 1's DQN 5 obs row at the demo budget (init and
update), PPO's CartPole chunk (`PPOConfig.cartpole()`, 5 updates per call as the time-to-475 run
uses; init and update), the simulator's step (vmapped over 128 worlds) and the evaluation of a
tree (Manual, Figure 13, 4 missions; its first call minus its second). For each: tracing and
lowering seconds, XLA compile seconds (wall) and the process's CPU seconds while compiling.

With `--against DIR` (another source tree, e.g. `git archive` of an earlier commit unpacked)
every measurement runs for DIR and for this checkout in alternating rounds, so a busy machine
slows both alike; the table gives medians over `--rounds` and their ratio.

    python benchmarks/compile_time.py [--quick] [--against DIR] [--rounds N]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(HERE) not in sys.path:  # after the source tree measured, whose `train` is the package
    sys.path.append(str(HERE))

import _report  # noqa: E402

PROGRAMS = ("dqn5_tree_chunk", "ppo_cartpole_chunk", "sim_step", "evaluation")
END_TO_END = ("demo_first_update", "cartpole_cold_to_475")
LIMIT_S = 600


# ----------------------------------------------------------------------------- workers
def _timed_compile(fn: Any, *args: Any) -> dict[str, float]:
    """Trace+lower seconds, then XLA compile wall and CPU seconds of jit(fn) at args."""
    import jax

    start = time.perf_counter()
    lowered = jax.jit(fn).trace(*args).lower()
    traced = time.perf_counter()
    cpu = time.process_time()
    lowered.compile()
    return {"lower_s": traced - start, "compile_s": time.perf_counter() - traced,
            "compile_cpu_s": time.process_time() - cpu}


def _pair(init: Any, update: Any, key: Any) -> dict[str, float]:
    import jax

    a = _timed_compile(init, key)
    b = _timed_compile(update, jax.eval_shape(init, key))
    return {**{f"init_{k}": v for k, v in a.items()}, **{f"update_{k}": v for k, v in b.items()},
            "compile_s": a["compile_s"] + b["compile_s"],
            "compile_cpu_s": a["compile_cpu_s"] + b["compile_cpu_s"],
            "lower_s": a["lower_s"] + b["lower_s"]}


def worker(name: str) -> dict[str, float]:
    """One measurement, in this (fresh) process."""
    import jax

    key = jax.random.key(0)
    if name == "dqn5_tree_chunk":
        from train.nodes.trainer import make_tree_trainer
        from train.thesis import exp1

        trainer = make_tree_trainer(exp1.learning_setup(exp1.configuration("DQN 5 obs"), "demo"))
        return _pair(trainer.init, trainer.update, key)
    if name == "ppo_cartpole_chunk":
        from train.algos.ppo import PPOConfig, make_train
        from train.envs.gymnax import make_gymnax

        env, params = make_gymnax("CartPole-v1")
        trainer = make_train(PPOConfig.cartpole(updates_per_call=5), env, params)
        return _pair(trainer.init, trainer.update, key)
    if name == "sim_step":
        import jax.numpy as jnp

        import sims
        from sims import commands

        params, static = sims.make_scenario("skeleton_arena")
        worlds = jax.jit(lambda k: sims.make_pool(k, params, static, 128))(key)
        cmd = {k: jnp.broadcast_to(v, (128,) + jnp.shape(v)) for k, v in commands.noop().items()}
        return _timed_compile(jax.vmap(sims.step, in_axes=(0, 0, None)), worlds, cmd, params)
    if name == "evaluation":
        from train.thesis import exp1
        from train.thesis.arenas import exp1_worlds

        worlds = exp1_worlds()
        config = exp1.configuration("Manual")
        times = []
        for _ in range(2):
            start = time.perf_counter()
            result = exp1.evaluate_fixed(config, worlds, 4, jax.random.key(1))
            jax.block_until_ready(jax.tree.leaves(result))
            times.append(time.perf_counter() - start)
        return {"compile_s": times[0] - times[1], "first_call_s": times[0],
                "second_call_s": times[1]}
    if name == "cartpole_cold_to_475":
        import importlib.util

        from train.algos import ppo

        spec = importlib.util.spec_from_file_location("train_bench", HERE / "train.py")
        bench_train = importlib.util.module_from_spec(spec)  # benchmarks/train.py, not train/
        sys.modules["train_bench"] = bench_train
        spec.loader.exec_module(bench_train)

        res = bench_train.ours_to_target(ppo.make_train, ppo.PPOConfig.cartpole(), 5)
        return {"seconds_to_475": res.seconds_to_475 or float("nan"), "wall_s": res.wall_s}
    raise ValueError(f"unknown measurement {name!r}; choose one of {PROGRAMS + END_TO_END}")


# ----------------------------------------------------------------------------- driver
def _env(tree: Path, cache: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("XLA_")}
    env.update({"PYTHONPATH": f"{tree}{os.pathsep}{HERE}", "JAX_COMPILATION_CACHE_DIR": cache,
                "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", "JAX_PLATFORMS": "cpu"})
    return env


def run_worker(tree: Path, name: str) -> dict[str, float]:
    """`worker(name)` in a fresh process importing `tree`'s packages, with an empty cache."""
    with tempfile.TemporaryDirectory(prefix="jaxbt_compile_bench_") as cache:
        if name == "demo_first_update":
            return demo_first_update(tree, cache)
        code = (f"import sys; sys.path[:0] = [{str(tree)!r}, {str(HERE)!r}]; import json; "
                f"import compile_time as c; print(json.dumps(c.worker({name!r})))")
        done = subprocess.run([sys.executable, "-c", code], env=_env(tree, cache), cwd=tree,
                              capture_output=True, text=True, timeout=LIMIT_S)
        if done.returncode != 0:
            raise RuntimeError(f"{name} in {tree} failed:\n{done.stderr[-2000:]}")
        return json.loads(done.stdout.strip().splitlines()[-1])


PROGRESS = re.compile(r"\|\s*([1-9]\d*)/\d+\s*\[")


def demo_first_update(tree: Path, cache: str) -> dict[str, float]:
    """Seconds from starting `jaxbt demo` (a fresh interpreter) to its progress bar's first
    completed update; the process is stopped there."""
    with tempfile.TemporaryDirectory(prefix="jaxbt_demo_") as out:
        cmd = [sys.executable, "-c", f"import sys; sys.path.insert(0, {str(tree)!r}); "
               "from train.cli import main; sys.exit(main(sys.argv[1:]))", "demo", "--out", out]
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, env=_env(tree, cache), cwd=tree, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE)
        seen = b""
        try:
            while time.perf_counter() - start < LIMIT_S:
                chunk = os.read(proc.stderr.fileno(), 4096)
                if not chunk:
                    break
                seen += chunk
                if PROGRESS.search(seen.decode("utf-8", "replace")):
                    return {"seconds": time.perf_counter() - start}
        finally:
            proc.kill()
            proc.wait()
    raise RuntimeError(f"jaxbt demo in {tree} showed no training update:\n"
                       f"{seen.decode('utf-8', 'replace')[-2000:]}")


def headline(name: str, r: dict[str, float]) -> float:
    return r.get("compile_s", r.get("seconds", r.get("seconds_to_475", float("nan"))))


def measure(trees: dict[str, Path], names: tuple[str, ...], rounds: int) -> dict:
    """Every measurement for every tree, tree after tree within a round, round after round."""
    out: dict[str, dict[str, list[dict]]] = {t: {n: [] for n in names} for t in trees}
    for r in range(rounds):
        for name in names:
            for label, tree in trees.items():
                res = run_worker(tree, name)
                out[label][name].append(res)
                print(f"round {r} {label:8s} {name:22s} {headline(name, res):7.2f} s  "
                      + " ".join(f"{k}={v:.2f}" for k, v in res.items()), flush=True)
    return out


def markdown(results: dict, names: tuple[str, ...], rounds: int, against: str | None) -> str:
    labels = list(results)
    lines = ["## Time to the first result: compile seconds", "",
             "Each figure in a fresh process with an empty persistent compilation cache "
             f"(median [lowest, highest] of {rounds} rounds"
             + (f"; `before` is the source tree `{against}`, run alternately with this "
                "checkout" if against else "") + "). Programs: XLA compile seconds (wall; "
             "tracing and lowering apart) of init + update for the DQN 5 obs tree-training "
             "chunk (demo budget) and PPO's CartPole chunk (5 updates), of the simulator step "
             "(128 worlds), and of a tree's evaluation (first call minus second). End to end: "
             "`jaxbt demo` from start to its first training update, and the cold CartPole time "
             "to a greedy return of 475 (`PPOConfig.cartpole()`). On a shared machine the CPU "
             "seconds of compiling are steadier than the wall seconds.", "",
             "| measurement | " + " | ".join(f"{lab} s" for lab in labels)
             + (" | after / before |" if len(labels) == 2 else " |"),
             "|---" * (len(labels) + 1 + (len(labels) == 2)) + "|"]

    def stats(rows: list[dict], key: str) -> tuple[float, float, float]:
        v = np.array([r.get(key, np.nan) for r in rows], float)
        return float(np.median(v)), float(np.min(v)), float(np.max(v))

    for name in names:
        keys = [("compile_s", "compile"), ("compile_cpu_s", "compile, CPU s"),
                ("init_compile_cpu_s", "init compile, CPU s"), ("lower_s", "trace+lower")] \
            if name in PROGRAMS else \
            [("seconds" if name == "demo_first_update" else "seconds_to_475", "")]
        for key, what in keys:
            if key not in results[labels[0]][name][0]:
                continue
            cells = [stats(results[lab][name], key) for lab in labels]
            row = f"| {name} {what} | " + " | ".join(
                f"{m:.2f} [{lo:.2f}, {hi:.2f}]" for m, lo, hi in cells)
            if len(labels) == 2:
                row += f" | {cells[1][0] / cells[0][0]:.2f}"
            lines.append(row + " |")
    lines += ["", "Targets: `jaxbt demo` at its first update within 8 s, cold CartPole to 475 "
              "under 5 s. Load average at the end: "
              f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores."]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="one round, programs only")
    parser.add_argument("--against", help="another source tree to measure alternately")
    parser.add_argument("--rounds", type=int, default=None)
    parser.add_argument("--only", nargs="*", help="measurements to run (default: all)")
    args = parser.parse_args()
    rounds = args.rounds or (1 if args.quick else 3)
    names = tuple(args.only) if args.only else (PROGRAMS if args.quick else PROGRAMS + END_TO_END)
    trees = {"after": ROOT} if not args.against else {"before": Path(args.against).resolve(),
                                                       "after": ROOT}
    results = measure(trees, names, rounds)
    _report.write_section("compile_time", markdown(results, names, rounds, args.against))
    _report.emit({"bench": "compile_time", "rounds": rounds, "results": results})


if __name__ == "__main__":
    main()

"""Experiment 4's house trees: world-steps per second of the Manual and the learned tree driving
`house_building` worlds, and training ticks per second of the learned tree's two nodes.

A world-step = the house observation (`sims.house.observe`) + one tick of the tree (the learned
one with both nodes' networks choosing, `train.thesis.exp4.learning_setup`'s policies) + one
simulator step, every world, scanned `--steps` times in one jitted call; compile is excluded (a
warm-up call first) and the figure is the median over `--repeats` calls, with their spread.
Training: calls of `exp4.learning_setup`'s `trainer.update` (`updates_per_call` updates, each a
rollout chunk and both nodes' DQN updates) at `--train-worlds` worlds, after a warm-up call.
When the Manual tree is under the target, the step is split: step alone, observe + step,
observe + tick + step, each at the same batch.

    python benchmarks/house.py [--quick] [--batch 4096] [--no-write]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import _report  # noqa: E402

TARGET = 300_000
"""The issue's target at 4096 worlds for the Manual tree (world-steps/s)."""
POOL = 64
"""Generated worlds, tiled to the batch (the scenario's random layouts)."""


def tile(tree: Any, n: int) -> Any:
    """A batch of n worlds repeating the generated ones (leading axis) in order."""
    import jax
    import jax.numpy as jnp

    m = jax.tree.leaves(tree)[0].shape[0]
    return jax.tree.map(lambda a: a[jnp.arange(n) % m], tree)


def batch_of(env: Any, n: int) -> tuple[Any, Any]:
    """n worlds (each with its own key) and their observations."""
    import jax

    pool = env.make_pool(jax.random.key(0), min(POOL, n))
    obs, worlds = tile(pool.obs, n), tile(pool.state, n)
    return obs, worlds.replace(key=jax.random.split(jax.random.key(1), n))


def tree_run(env: Any, tree: Any, params: Any, n: int, steps: int, part: str = "all"
             ) -> Callable:
    """jit((obs, worlds, tree state), key) -> the carry after `steps` world-steps; `part`:
    "all" (tick, step, observe), "observe" (step and observe, a fixed command) or "step"."""
    import jax

    import sims
    from sims import commands

    tick = jax.vmap(tree.tick, in_axes=(None, 0, 0, 0))
    fixed = jax.tree.map(lambda a: jax.numpy.broadcast_to(a, (n,)), commands.make(forward=1))
    observe = jax.vmap(env.observation, in_axes=(0, None))
    step = jax.vmap(lambda w, c: sims.step(w, dict(c), env.params, checked=env.checked))

    def body(carry, k):
        obs, worlds, state = carry
        if part == "all":
            out = tick(params, state, obs, jax.random.split(k, n))
            cmd, state = out.command, out.state
        else:
            cmd = fixed
        worlds = step(worlds, cmd)
        if part != "step":
            obs = observe(worlds, env.params)
        return (obs, worlds, state), None

    return jax.jit(lambda carry, key: jax.lax.scan(body, carry, jax.random.split(key, steps))[0])


def timed(fn: Callable[[int], Any], repeats: int) -> list[float]:
    """Wall seconds of `fn(i)` (blocked on) for i in 1..repeats, after a warm-up `fn(0)`."""
    import jax

    jax.block_until_ready(fn(0))
    out = []
    for i in range(1, repeats + 1):
        start = time.perf_counter()
        jax.block_until_ready(fn(i))
        out.append(time.perf_counter() - start)
    return out


def rates(work: float, seconds: list[float]) -> dict[str, float]:
    """Median, min and max of `work / seconds` over the repeats."""
    r = [work / s for s in seconds]
    return {"median": statistics.median(r), "min": min(r), "max": max(r)}


def world_rate(env: Any, tree: Any, params: Any, n: int, steps: int, repeats: int,
               part: str = "all") -> dict[str, float]:
    import jax

    obs, worlds = batch_of(env, n)
    carry = (obs, worlds, jax.vmap(lambda _: tree.init())(jax.numpy.arange(n)))
    run = tree_run(env, tree, params, n, steps, part)
    return rates(n * steps, timed(lambda i: run(carry, jax.random.key(10 + i)), repeats))


def train_rate(worlds: int, calls: int) -> tuple[dict[str, float], dict[str, Any]]:
    """Training ticks/s of `exp4.learning_setup` at `worlds` worlds (the house's quick budget's
    schedule otherwise), over `calls` jitted update calls after a warm-up call."""
    import jax

    from train.nodes.trainer import make_tree_trainer
    from train.thesis import exp4
    from train.thesis.budgets import replace_budget

    budget = replace_budget(exp4.house_budget("quick"), num_worlds=worlds, pool_size=worlds)
    trainer = make_tree_trainer(exp4.learning_setup(budget))
    start = time.perf_counter()
    state = jax.jit(trainer.init)(jax.random.key(0))
    update = jax.jit(trainer.update).lower(state).compile()
    compile_s = time.perf_counter() - start
    per_call = trainer.config.steps_per_update * trainer.config.updates_per_call
    holder = [state]

    def call(_):
        holder[0] = update(holder[0])[0]
        return holder[0].env_steps

    seconds = timed(call, calls)
    algo = trainer.learners[exp4.MOVEMENT].config
    return rates(per_call, seconds), {
        "worlds": worlds, "ticks_per_call": per_call, "calls": calls,
        "gradient_steps_per_update": algo.gradient_steps, "batch_size": algo.batch_size,
        "compile_s": round(compile_s, 1)}


def _fmt(r: dict[str, float]) -> str:
    return f"{r['median']:,.0f} ({r['min']:,.0f}-{r['max']:,.0f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    parser.add_argument("--batch", type=int, default=4096, help="worlds stepped at once")
    parser.add_argument("--steps", type=int, default=None, help="world-steps per timed call")
    parser.add_argument("--repeats", type=int, default=None, help="timed calls per figure")
    parser.add_argument("--train-worlds", type=int, default=None,
                        help="worlds of the training run (default: the house's, "
                        "exp4.TRAIN_WORLDS)")
    parser.add_argument("--train-calls", type=int, default=None, help="timed update calls")
    parser.add_argument("--profile", action="store_true",
                        help="split the Manual tree's step even when it meets the target")
    parser.add_argument("--no-write", action="store_true", help="do not touch BENCHMARKS.md")
    args = parser.parse_args()
    steps = args.steps or (10 if args.quick else 20)
    repeats = args.repeats or (3 if args.quick else 5)
    train_calls = args.train_calls or (3 if args.quick else 5)

    import jax

    from train.nodes.trainer import make_tree_trainer
    from train.thesis import exp4
    from train.thesis.budgets import replace_budget

    train_worlds = args.train_worlds or exp4.TRAIN_WORLDS
    n = args.batch
    load0 = _load()
    env = exp4.worlds("roof")
    manual = exp4.compile_house(exp4.manual_tree(), env)
    learned = make_tree_trainer(exp4.learning_setup(replace_budget("quick", num_worlds=16,
                                                                   pool_size=16), env))
    learned_params = learned.greedy_params(learned.init_params(jax.random.key(3)))
    world = {"manual_tree": world_rate(env, manual, {}, n, steps, repeats),
             "learned_tree": world_rate(env, learned.tree, learned_params, n, steps, repeats)}
    for name, r in world.items():
        print(f"{name}: {_fmt(r)} world-steps/s at {n} worlds (median, min-max of {repeats})",
              flush=True)
    parts = {}
    if world["manual_tree"]["median"] < TARGET or args.profile:
        for part in ("step", "observe"):
            parts[part] = world_rate(env, manual, {}, n, steps, repeats, part)
            print(f"  {part}: {_fmt(parts[part])}", flush=True)
    train, train_meta = train_rate(train_worlds, train_calls)
    print(f"training: {_fmt(train)} ticks/s at {train_worlds} worlds", flush=True)
    load1 = _load()
    result = {"bench": "house", "batch": n,
              "world_steps_per_s": {k: round(v["median"]) for k, v in world.items()},
              "train_ticks_per_s": round(train["median"]),
              "train_worlds": train_worlds,
              "spread": {**{k: _rounded(v) for k, v in world.items()},
                         "train": _rounded(train)},
              "manual_split": {k: round(v["median"]) for k, v in parts.items()},
              "train_detail": train_meta, "steps_per_call": steps, "repeats": repeats,
              "load_average": [load0, load1]}
    if not args.no_write:
        _report.write_section("house", markdown(result, world, parts, train, train_meta))
    _report.emit(result)


def markdown(result: dict, world: dict, parts: dict, train: dict, meta: dict) -> str:
    n = result["batch"]
    lines = ["## Experiment 4's house trees (`benchmarks/house.py`)", "",
             f"World-steps per second at {n} worlds (`house_building` with the roof, house "
             f"observation + tree tick + step, {result['steps_per_call']} steps per jitted call, "
             f"median and min-max of {result['repeats']} calls after a warm-up; the learned tree "
             "with both nodes' untrained networks acting greedily):", "",
             "| tree | world-steps/s | min | max |", "|---|---|---|---|"]
    for name, r in world.items():
        lines.append(f"| {name} | {r['median']:,.0f} | {r['min']:,.0f} | {r['max']:,.0f} |")
    m = world["manual_tree"]["median"]
    lines += ["", f"Manual tree: {m:,.0f} vs the target {TARGET:,} "
              f"({'met' if m >= TARGET else 'not met'})."]
    if parts:
        lines += ["", "The Manual tree's world-step split (same batch; the tree's time is the "
                  "gap between the rows):", "", "| run | world-steps/s |", "|---|---|",
                  f"| step alone (fixed command) | {parts['step']['median']:,.0f} |",
                  f"| step + house observe | {parts['observe']['median']:,.0f} |",
                  f"| step + house observe + Manual tick | {m:,.0f} |"]
    lines += ["", f"Training (`exp4.learning_setup`, the house's quick budget at "
              f"{meta['worlds']} worlds: {meta['ticks_per_call']:,} ticks per call, "
              f"{meta['gradient_steps_per_update']} gradient steps of {meta['batch_size']} per "
              f"update and node, median and min-max of {meta['calls']} calls after a warm-up, "
              f"compile {meta['compile_s']} s): {train['median']:,.0f} ticks/s "
              f"({train['min']:,.0f}-{train['max']:,.0f}).", "",
              f"Load average (1 min) at the start and end: {result['load_average'][0]}, "
              f"{result['load_average'][1]} (shared cores)."]
    return "\n".join(lines)


def _rounded(r: dict[str, float]) -> dict[str, int]:
    return {k: round(v) for k, v in r.items()}


def _load() -> float:
    import os

    return round(os.getloadavg()[0], 2)


if __name__ == "__main__":
    main()

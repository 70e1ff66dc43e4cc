"""Seeds trained together: wall time of N seeds of a row in one vmapped program against one seed.

    python benchmarks/seeds.py --quick      # 8 seeds of "DQN 5 obs", 32 worlds per seed

Both sides train Experiment 1's "DQN 5 obs" tree (`train.thesis.exp1.learning_setup`) with the
same worlds per seed: one is the plain `TreeTrainer.update`, the other `SeedTrainer(trainer, N)`
(`train.nodes.seeds`). After compiling and warming both, rounds alternate A and B, each timing
`--calls` jitted update calls (a call is `updates_per_call` rollout chunks with their learning
updates), so a shared machine's load falls on both alike. A third program, one seed with N times
the worlds, gives the floor: the N seeds tick as many worlds as it does (and make N times its
gradient steps), so their ratio to one seed cannot fall below its ratio. Prints the medians with
their spread and the ratio; the final JSON line is
`{"bench": "seeds", "seeds": N, "time_ratio_vs_one": ...}`; `--write` puts the figures into
BENCHMARKS.md (section `seeds`).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax  # noqa: E402

from benchmarks._report import emit, write_section  # noqa: E402
from train.nodes.seeds import SeedTrainer, seed_keys  # noqa: E402
from train.nodes.trainer import make_tree_trainer  # noqa: E402
from train.thesis import exp1  # noqa: E402
from train.thesis.budgets import replace_budget  # noqa: E402


def timed(update, state, calls: int) -> tuple[float, object]:
    start = time.perf_counter()
    for _ in range(calls):
        state, metrics = update(state)
    jax.block_until_ready((state, metrics))
    return (time.perf_counter() - start) / calls, state


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="32 worlds per seed, 5 rounds")
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--worlds", type=int, default=None, help="worlds per seed (128; quick 32)")
    p.add_argument("--rounds", type=int, default=None, help="A/B rounds (9; quick 5)")
    p.add_argument("--calls", type=int, default=2, help="update calls timed per round")
    p.add_argument("--write", action="store_true", help="write the BENCHMARKS.md section")
    args = p.parse_args()
    worlds = args.worlds or (32 if args.quick else 128)
    rounds = args.rounds or (5 if args.quick else 9)
    def budget_for(n: int):
        return replace_budget("quick", num_worlds=n, pool_size=n, total_steps=n * 8 * 8 * 1000)

    budget = budget_for(worlds)
    config = exp1.configuration("DQN 5 obs")
    trainer = make_tree_trainer(exp1.learning_setup(config, budget))
    wide_trainer = make_tree_trainer(exp1.learning_setup(config, budget_for(worlds * args.seeds)))
    together = SeedTrainer(trainer, args.seeds)
    keys = seed_keys(range(args.seeds))
    one_update, many_update = jax.jit(trainer.update), jax.jit(together.update)
    wide_update = jax.jit(wide_trainer.update)
    one = jax.jit(trainer.init)(keys[0])
    many = jax.jit(together.init)(keys)
    wide = jax.jit(wide_trainer.init)(keys[0])
    # compile, then run past learning_starts so both sides do their gradient steps
    warm = max(1, -(-trainer.learners["Fight"].config.learning_starts
                     // (worlds * budget.dqn_rollout_steps * budget.updates_per_call)))
    for _ in range(warm + 1):
        one = jax.block_until_ready(one_update(one))[0]
        many = jax.block_until_ready(many_update(many))[0]
        wide = jax.block_until_ready(wide_update(wide))[0]
    t_one, t_many, t_wide = [], [], []
    for _ in range(rounds):
        t, one = timed(one_update, one, args.calls)
        t_one.append(t)
        t, many = timed(many_update, many, args.calls)
        t_many.append(t)
        t, wide = timed(wide_update, wide, args.calls)
        t_wide.append(t)
    m_one, m_many, m_wide = (statistics.median(t) for t in (t_one, t_many, t_wide))
    ratios = [b / a for a, b in zip(t_one, t_many, strict=True)]
    wide_ratios = [b / a for a, b in zip(t_one, t_wide, strict=True)]
    ratio, floor = m_many / m_one, m_wide / m_one
    ticks = worlds * budget.dqn_rollout_steps * budget.updates_per_call
    device = jax.devices()[0].device_kind
    lines = [
        f"{args.seeds} seeds of Experiment 1's \"DQN 5 obs\" trained together in one vmapped "
        f"program (`train.nodes.seeds.SeedTrainer`) against one seed, {worlds} worlds per seed, "
        f"on {device} ({jax.default_backend()}); one update call = "
        f"{budget.updates_per_call} rollout chunks of {budget.dqn_rollout_steps} ticks with "
        f"their DQN updates ({ticks:,} world ticks per seed). {rounds} alternating rounds of "
        f"{args.calls} calls after warm-up; the machine is shared, so only the ratio within a "
        "round is meaningful.",
        "",
        "| | median s / update call | range | world ticks / s (all seeds) |",
        "|---|---|---|---|",
        f"| 1 seed | {m_one:.3f} | {min(t_one):.3f} - {max(t_one):.3f} | "
        f"{ticks / m_one:,.0f} |",
        f"| {args.seeds} seeds together | {m_many:.3f} | {min(t_many):.3f} - {max(t_many):.3f} | "
        f"{args.seeds * ticks / m_many:,.0f} |",
        f"| 1 seed, {args.seeds * worlds} worlds (the floor) | {m_wide:.3f} | "
        f"{min(t_wide):.3f} - {max(t_wide):.3f} | {args.seeds * ticks / m_wide:,.0f} |",
        "",
        f"Time ratio {args.seeds} seeds / 1 seed: **{ratio:.2f}x** (per-round ratios "
        f"{min(ratios):.2f} - {max(ratios):.2f}; target <= 3x; {args.seeds} runs one after "
        f"another would cost {args.seeds}x).",
        "",
        f"Floor: one seed with {args.seeds}x the worlds takes **{floor:.2f}x** one seed "
        f"(per round {min(wide_ratios):.2f} - {max(wide_ratios):.2f}). The {args.seeds} seeds "
        f"tick as many worlds as it does and make {args.seeds}x its gradient steps, so their "
        f"ratio cannot go below it: the seeds cost {ratio / floor:.2f}x this floor. Where the "
        "floor is above the target, one seed's worlds already keep the CPU busy and the world "
        "ticks themselves bound it, not the vmap over seeds.",
    ]
    text = "\n".join(lines)
    print(text)
    if args.write:
        write_section("seeds", "## Seeds trained together (`benchmarks/seeds.py`)\n\n" + text)
    emit({"bench": "seeds", "seeds": args.seeds, "time_ratio_vs_one": round(ratio, 3),
          "one_s": round(m_one, 4), "together_s": round(m_many, 4), "worlds_per_seed": worlds,
          "floor_ratio_one_seed_n_worlds": round(floor, 3),
          "device": device})


if __name__ == "__main__":
    main()

"""Experiment 2's trained control nodes, the reused policy and Manual re-evaluated on the same
missions (one key), more of them than the table's 50, so the Manual comparison is not noise.

    python benchmarks/exp2_reevaluate.py [--folder results/exp2_long] [--episodes 200]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # the repo's train/, not train.py
from train.nodes.policies import import_policy
from train.nodes.trainer import make_tree_trainer
from train.thesis import exp2
from train.thesis.arenas import exp2_worlds
from train.thesis.budgets import Budget
from train.thesis.rows import evaluate, fixed_row, setup


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--folder", default="results/exp2_long", help="an exp2 results folder")
    p.add_argument("--reuse", default="results/exp2/exp1_source/checkpoints/dqn_8_move_stop.jbt")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=123)
    args = p.parse_args()
    worlds = exp2_worlds()
    key = jax.random.key(args.seed)
    budget = Budget(eval_mode="as_trained", eval_episodes=args.episodes)
    configs = {c.name: c for c in exp2.configurations()}
    policies = {"DQN": Path(args.folder) / "checkpoints" / "dqn__control.jbt",
                "DQN+turn": Path(args.folder) / "checkpoints" / "dqn_turn__control.jbt",
                "DQN+reuse": Path(args.reuse)}
    results = {}
    for name, path in policies.items():
        trainer = make_tree_trainer(setup(configs[name].build(), worlds,
                                               (exp2.CONTROL_NODE,), budget))
        params = {exp2.CONTROL_NODE: import_policy(path, trainer, exp2.CONTROL_NODE)}
        results[name], _ = evaluate(trainer, params, worlds, args.episodes, key, False,
                                         "as_trained")
    results["Manual"] = fixed_row(configs["Manual"], worlds, args.episodes, key,
                                      typed=False).evaluation
    for name, ev in results.items():
        r = np.asarray(ev.reward)
        print(f"{name:>10}: reward {r.mean():7.1f} (s.e. {r.std() / np.sqrt(len(r)):4.1f})  "
              f"health {np.mean(ev.health):5.2f}  steps {np.mean(ev.steps):6.1f}")


if __name__ == "__main__":
    main()

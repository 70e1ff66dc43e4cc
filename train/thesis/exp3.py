"""Experiment 3 (Section 6, Table 5): one learning node per enemy type on `mob_rotation`.

    rows = run_exp3("results/exp3", budget="quick")

Trees (trees.md, Section 6):
- `type_tree(n_types, observe_type)`: Figures 30 and 31, one copy of Figure 24's `*Control`
  (`exp2.control_node`) per enemy type (`train.nodes.policies.copy_subtree`), chosen by
  `(enemy is creeper?)` / `(enemy is zombie?)`; the nodes of the types in `observe_type` also
  observe the enemy type.
- Observation's tree is `exp2.control_tree(turn=True, observe_type=True)`: Figure 24 whose node
  also observes the enemy type (Discrete(3)).

The rows: 2 types (Figure 30), 3 types (Figure 31), No type info (Figure 24, one policy),
Observation (one policy observing the enemy type) and Combined (Figure 31 with, per enemy type,
the best policy of all the others by that type's mean health, Observation's included (its nodes
then observe the type), frozen; for the creeper also a policy newly trained alone, kept if its
selection evaluation beats the others' creeper policies). Missions are drawn with type
probabilities proportional to 1 / (Manual's mean mission length of that type), so each type
gets about the same number of ticks (`train.envs.typed`); Combined's creeper node trains on
creeper missions only. Every configuration is evaluated on `eval_episodes` missions of each
type.

The results folder is Experiment 1's (`train.thesis.report`), plus `per_type.md`,
`per_type.json` and `box_by_type_<metric>.png` (Figures 33-35).

With `seeds=N` the trained rows train N seeds together (`train.nodes.seeds`); Combined is
assembled per seed from that seed's rows, its creeper node trained seed by seed (the picks, and
so the tree, may differ between seeds).
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import jax
import numpy as np

from jaxbt import Fallback, Node
from jaxbt import Sequence as SequenceNode
from train.envs.typed import inverse_length_weights
from train.nodes.policies import copy_subtree, import_policy, retrain_node
from train.nodes.seeds import pool_evaluations, seed_path, split_keys, stack_seeds
from train.nodes.trainer import make_tree_trainer
from train.thesis import report, rows
from train.thesis.arenas import EXP1_OVERRIDES, exp3_worlds
from train.thesis.budgets import Budget, ExperimentError, budget_of
from train.thesis.exp1 import experiment_keys, mission_curve
from train.thesis.exp2 import CONTROL_NODE, control_node, control_tree, manual_tree2
from train.thesis.leaves import (
    ENEMY_TYPES,
    ThesisTreeError,
    compile_fight_tree,
    enemy_is,
    fight_conditions,
)

THESIS_TABLE5 = {"2 types": (1375.72, 14.06), "3 types": (1539.1, 10.1),
                 "No type info": (730.34, 5.1), "Observation": (1531.68, 12.37),
                 "Combined": (1176.59, 17.38)}
"""Table 5's (mean reward, mean health)."""

TYPE_GROUPS: dict[int, tuple[tuple[str, ...], ...]] = {
    2: (("creeper",), ("skeleton", "zombie")),
    3: (("creeper",), ("zombie",), ("skeleton",)),
}
"""The branches of Figures 30 (2 types) and 31 (3 types), first match first; the last branch
has no condition (it takes every other type)."""


# ---------------------------------------------------------------- trees


def type_node_name(group: tuple[str, ...]) -> str:
    """The learning node of one branch: ('skeleton', 'zombie') -> 'Control skeleton zombie'."""
    return " ".join((CONTROL_NODE, *group))


def type_tree(n_types: int, observe_type: frozenset[str] | set[str] = frozenset()) -> Node:
    """Figure 30 (`n_types=2`) or 31 (3): a copy of Figure 24's `*Control` per branch of
    `TYPE_GROUPS[n_types]`, each its own learning node named by `type_node_name`. A branch
    whose group has an enemy in `observe_type` also observes the enemy type (as Observation's
    `control_tree`), so that node takes the Observation policy unchanged."""
    if n_types not in TYPE_GROUPS:
        raise ThesisTreeError(f"n_types must be one of {sorted(TYPE_GROUPS)}, got {n_types}")
    unknown = sorted(set(observe_type) - set(ENEMY_TYPES))
    if unknown:
        raise ThesisTreeError(f"type_tree: observe_type names unknown enemy types {unknown}; "
                              f"known: {ENEMY_TYPES}")
    groups = TYPE_GROUPS[n_types]
    branches: list[Node] = []
    for i, group in enumerate(groups):
        template = control_node(turn=True, observe_type=bool(set(group) & set(observe_type)))
        node = copy_subtree(template, {CONTROL_NODE: type_node_name(group)})
        if i == len(groups) - 1:
            branches.append(node)
        else:
            test = enemy_is(group[0])
            branches.append(SequenceNode([test, node], name=f"{'/'.join(group)} branch"))
    return SequenceNode([fight_conditions()["enemy close?"],
                         Fallback(branches, name="type switch")], name=f"{n_types} types fight")


def type_node_names(n_types: int) -> tuple[str, ...]:
    return tuple(type_node_name(g) for g in TYPE_GROUPS[n_types])


def node_for_type(n_types: int, enemy: str) -> str:
    """Which learning node of `type_tree(n_types)` fights `enemy`."""
    for group in TYPE_GROUPS[n_types]:
        if enemy in group:
            return type_node_name(group)
    raise ThesisTreeError(f"unknown enemy type {enemy!r}; known: {ENEMY_TYPES}")


# ---------------------------------------------------------------- configurations


def _row(name: str, kind: str, tree: str, observation: str = "5 obs") -> rows.TreeConfiguration:
    make, nodes = {
        "2 types": (partial(type_tree, 2), type_node_names(2)),
        "3 types": (partial(type_tree, 3), type_node_names(3)),
        "control turn": (partial(control_tree, turn=True), (CONTROL_NODE,)),
        "observation": (partial(control_tree, turn=True, observe_type=True), (CONTROL_NODE,)),
    }[tree]
    return rows.TreeConfiguration(name, kind, tree, observation, make=make, nodes=nodes)


EXP3: tuple[rows.TreeConfiguration, ...] = (
    _row("2 types", "dqn", "2 types"),
    _row("3 types", "dqn", "3 types"),
    _row("No type info", "dqn", "control turn"),
    _row("Observation", "dqn", "observation", "5 obs + enemy type"),
    _row("Combined", "combined", "3 types"),
)
"""Table 5's rows in the thesis's order."""


def configurations(names: Sequence[str] | None = None) -> tuple[rows.TreeConfiguration, ...]:
    """The named rows of `EXP3` (case-insensitive, '_' = ' '), or all of them."""
    return rows.select(EXP3, "exp3", names)


# ---------------------------------------------------------------- running


def mission_weights(n: int, key: jax.Array) -> tuple[tuple[float, ...], list[float]]:
    """(type probabilities, Manual's mean mission length per type) for `TypedWorlds`."""
    worlds = exp3_worlds()
    tree = compile_fight_tree(manual_tree2(), worlds.params, worlds.static)
    ev, types = rows.evaluate(tree, None, worlds, n, key, typed=True)
    lengths = [float(np.mean(ev.steps[types == t])) for t in range(len(ENEMY_TYPES))]
    return inverse_length_weights(lengths), lengths


@dataclass(frozen=True)
class PolicyPick:
    """A candidate policy for one enemy type's node of Combined: where it comes from, whether
    its node observes the enemy type (Observation's does), and its health and reward on that
    type's missions."""

    configuration: str
    node: str
    params: Any
    observes_type: bool
    health: float
    reward: float

    @property
    def score(self) -> tuple[float, float]:
        return (self.health, self.reward)

    def describe(self) -> str:
        return (f"{self.configuration}'s {self.node!r} (health {self.health:.2f}, reward "
                f"{self.reward:.1f})")


def type_candidates(results: Sequence[rows.TreeResult], enemy: str) -> list[PolicyPick]:
    """Every trained configuration's policy for `enemy` (the node that fights it), scored by
    that configuration's evaluation missions of `enemy`."""
    out = []
    for r in results:
        if r.config.kind != "dqn" or r.params is None or r.types is None:
            continue
        if r.config.tree in ("2 types", "3 types"):
            node = node_for_type(int(r.config.tree[0]), enemy)
        else:
            node = CONTROL_NODE
        s = r.per_type()[enemy]
        out.append(PolicyPick(r.config.name, node, r.params[node],
                              r.config.tree == "observation", float(s["health"]["mean"]),
                              float(s["reward"]["mean"])))
    return out


def pick_policy(candidates: Sequence[PolicyPick], enemy: str) -> PolicyPick:
    """The candidate with the best mean health on `enemy`, then the best mean reward (the
    first listed on a tie)."""
    if not candidates:
        raise ExperimentError(f"Combined needs at least one trained configuration (2 types, "
                              f"3 types, No type info or Observation) run before it, to pick "
                              f"its {enemy} policy from")
    best = candidates[0]
    for c in candidates[1:]:
        if c.score > best.score:
            best = c
    return best


def best_policy(results: Sequence[rows.TreeResult], enemy: str) -> PolicyPick:
    """`pick_policy` over every trained configuration in `results` (Observation included)."""
    return pick_policy(type_candidates(results, enemy), enemy)


def combined_tree(picks: Mapping[str, PolicyPick]):
    """Figure 31 whose per-type nodes observe the enemy type where their picked policy does."""
    return type_tree(3, observe_type=frozenset(e for e, p in picks.items() if p.observes_type))


def combined_row(config: rows.TreeConfiguration, done: Sequence[rows.TreeResult],
                 budget: Budget, key, out: Path | None, progress: bool,
                 training: rows.NodeTraining = rows.NodeTraining(),
                 world_overrides: Mapping[str, Any] | None = None, seed: int = 0
                 ) -> rows.TreeResult:
    """Combined: per enemy type the best policy of `done` by that type's mean health (then
    reward), frozen; for the creeper, first a policy trained alone on creeper missions, kept
    when its selection evaluation (its own key, creeper missions) beats the others' creeper
    policies. The assembled tree is evaluated on a third key (`world_overrides` go to
    `exp3_worlds`). `done` holds one seed's rows; `seed` names its files."""
    picks = {e: best_policy(done, e) for e in ("skeleton", "zombie")}
    creeper = node_for_type(3, "creeper")
    extra = dict(world_overrides or {})
    creeper_worlds = exp3_worlds((0.0, 0.0, 1.0), **extra)  # only the creeper node learns
    names = type_node_names(3)
    setup = rows.setup(combined_tree(picks), creeper_worlds, names, budget, training)
    frozen = {node_for_type(3, e): p.params for e, p in picks.items()}
    k_train, k_select, k_eval = jax.random.split(key, 3)
    start = time.perf_counter()
    result = retrain_node(setup, creeper, frozen, k_train, progress=progress,
                          log_dir=None if out is None else seed_path(out / "logs" / config.slug,
                                                                     seed))
    jax.block_until_ready(result.params)
    seconds = time.perf_counter() - start
    sel, _ = rows.evaluate(result.trainer, result.params, creeper_worlds,
                           budget.eval_episodes, k_select, False, budget.eval_mode)
    s = sel.summary()
    new = PolicyPick("Combined (new)", creeper, result.params[creeper], False,
                     float(s["health"]["mean"]), float(s["reward"]["mean"]))
    picks["creeper"] = pick_policy([new, *type_candidates(done, "creeper")], "creeper")
    worlds = exp3_worlds(**extra)
    final = rows.setup(combined_tree(picks), worlds, names, budget, training)
    trainer = make_tree_trainer(final)
    params = {node_for_type(3, e): p.params for e, p in picks.items()}
    ev, types = rows.evaluate(trainer, params, worlds, budget.eval_episodes, k_eval, True,
                              budget.eval_mode)
    rows.save_policies(out, config, trainer, params, seed)
    note = "; ".join(f"{e}: {p.describe()}" for e, p in picks.items() if e != "creeper")
    note += ("; creeper: " + ("newly trained alone (others frozen, creeper missions only), "
                              f"selection health {new.health:.2f}" if picks["creeper"] is new
                              else f"{picks['creeper'].describe()}, over the newly trained "
                                   f"creeper policy (selection health {new.health:.2f})"))
    note += "; scores are each source's own per-type evaluation"
    return rows.TreeResult(config, ev, int(result.state.env_steps), seconds,
                           mission_curve(result.history), params, types, note)


def combined_seeds(config: rows.TreeConfiguration, done: Sequence[rows.TreeResult],
                   budget: Budget, keys, out: Path | None, progress: bool,
                   training: rows.NodeTraining = rows.NodeTraining()) -> rows.TreeResult:
    """`combined_row` for each seed of `keys` (stacked) from that seed's rows of `done`, as
    one row over the seeds (its parameters are per seed only: the trees may differ)."""
    seeds = int(keys.shape[0])
    parts = [combined_row(config, [r.seed(s) for r in done], budget, keys[s], out, progress,
                          training, seed=s) for s in range(seeds)]
    if seeds == 1:
        return parts[0]
    return rows.TreeResult(
        config, pool_evaluations([p.evaluation for p in parts]), parts[0].training_steps,
        sum(p.train_seconds for p in parts), report.merge_curves([p.curve for p in parts]),
        parts[0].params, np.concatenate([p.types for p in parts]),
        " | ".join(f"seed {s}: {p.note}" for s, p in enumerate(parts)), seeds=seeds)


def run_exp3(out_dir: str | Path, budget: str | Budget = "full",
             configs: Sequence[str] | None = None, seed: int = 0, progress: bool = True,
             command: str | None = None, steps_factor: int = 3,
             sampling: str = "inverse length", training: rows.NodeTraining = rows.NodeTraining(),
             resume: bool = False, seeds: int = 1) -> list[dict[str, Any]]:
    """Run Experiment 3 and write its results folder; returns the table rows. Each trained
    configuration gets `steps_factor` x the budget's ticks (the thesis: 75 000 = 3 x 25 000);
    `sampling` is "inverse length" (see the module docstring) or "rotation" (uniform types).
    `seeds`: seeds per trained row (`seed`, `seed + 1`, ... trained together)."""
    # no retries: over mixed enemies a low validation mean is a weaker policy, not the
    # survive-and-never-kill stall that `exp1.STALLED_SCORE` separates in one-enemy missions;
    # set here so that table.json's budget says so
    budget = replace(budget_of(budget), retries=0)
    chosen = configurations(configs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    keys = split_keys(experiment_keys(seed, seeds), 2)
    k_weights, k_rows = keys[0, 0], keys[:, 1]
    if sampling == "inverse length":
        weights, lengths = mission_weights(budget.eval_episodes, k_weights)
    elif sampling == "rotation":
        weights, lengths = (1 / 3, 1 / 3, 1 / 3), None
    else:
        raise ExperimentError(f"sampling must be 'inverse length' or 'rotation', got "
                              f"{sampling!r}")
    worlds = exp3_worlds(weights)
    long_budget = replace(budget, total_steps=budget.total_steps * steps_factor)
    meta = exp3_meta(budget, seed, command, steps_factor, sampling, weights, lengths, training,
                     seeds)
    finished = report.resumed(out, meta, [c.name for c in chosen], resume)
    log = rows.printer(progress)
    results = [_restored(r, c, out, worlds, long_budget, training)
               for r, c in zip(finished, chosen, strict=False)]
    row_keys = split_keys(k_rows, len(chosen))
    for i, config in enumerate(chosen):
        k = row_keys[:, i]
        if i < len(finished):
            continue
        if config.kind == "combined":
            r = combined_seeds(config, results, budget, k, out, progress, training)
        else:
            r, _ = rows.train_row(config, worlds, long_budget, k, out, progress, typed=True,
                                  training=training)
        log(r)
        results.append(r)
        # after every row, so that a cut run keeps what it finished
        report.write_results(out, results, meta)
        write_per_type(out, results)
    return [r.row() for r in results]


def _restored(stored: report.StoredResult, config: rows.TreeConfiguration, out: Path, worlds,
              budget: Budget, training: rows.NodeTraining) -> rows.TreeResult:
    """A row a cut run finished, as a `TreeResult` again: its missions from the results folder
    and, for a trained row, its policies from `out/checkpoints` (what Combined picks from)."""
    row = stored.row()
    params, stacked = None, None
    if config.kind == "dqn":
        trainer = make_tree_trainer(rows.setup(config.build(), worlds, config.nodes, budget,
                                               training))
        per_seed = [{node: import_policy(rows.policy_path(out, config, node, s), trainer, node)
                     for node in config.nodes} for s in range(stored.seeds)]
        params, stacked = per_seed[0], stack_seeds(per_seed)
    return rows.TreeResult(config, stored.evaluation, row.get("training_steps", 0),
                           row.get("train_seconds", 0.0), stored.curve, params, stored.types,
                           row.get("note", ""), stored.seeds, stacked)


def exp3_meta(budget: Budget, seed: int, command: str | None, steps_factor: int,
              sampling: str, weights: Sequence[float], lengths: Sequence[float] | None,
              training: rows.NodeTraining = rows.NodeTraining(), seeds: int = 1) -> dict:
    """table.json's header for Experiment 3."""
    return {"experiment": "exp3", "scenario": "mob_rotation",
            "overrides": dict(EXP1_OVERRIDES), "budget": budget.__dict__,
            "node_training": asdict(training),
            "steps_factor": steps_factor, "sampling": sampling,
            "type_weights": dict(zip(ENEMY_TYPES, weights, strict=True)),
            "manual_mission_length": None if lengths is None
            else dict(zip(ENEMY_TYPES, lengths, strict=True)),
            "seed": seed, "seeds": seeds, "command": command}


def per_type_markdown(results: Sequence[rows.TreeResult]) -> str:
    """Per enemy type: one Table 5-form table."""
    parts = []
    for enemy in ENEMY_TYPES:
        table = [{"configuration": r.config.name, **r.per_type()[enemy],
                  "training_steps": r.training_steps} for r in results if r.types is not None]
        parts.append(report.table_markdown(table, f"{enemy}: evaluation missions"))
    return "\n".join(parts)


def write_per_type(out: Path, results: Sequence[rows.TreeResult]) -> dict[str, Path]:
    """per_type.md, per_type.json and box_by_type_<metric>.png (Figures 33-35)."""
    from train.io.plots import new_figure, save_figure

    paths = {"per_type.md": out / "per_type.md", "per_type.json": out / "per_type.json"}
    paths["per_type.md"].write_text(per_type_markdown(results))
    paths["per_type.json"].write_text(json.dumps(
        {r.config.name: r.per_type() for r in results}, indent=2) + "\n")
    n_types = len(ENEMY_TYPES)
    for metric in report.METRICS:
        figure, ax = new_figure(max(7.0, 1.2 * len(results) * n_types / 2), 4.5)
        data, positions, labels = [], [], []
        for i, r in enumerate(results):
            for t in range(n_types):
                data.append(np.asarray(getattr(r.evaluation, metric), np.float64)[r.types == t])
                positions.append(i * (n_types + 1) + t)
                labels.append(f"{r.config.name}\n{ENEMY_TYPES[t]}")
        ax.boxplot(data, positions=positions, showmeans=True)
        ax.set_xticks(positions, labels, rotation=70, ha="right", fontsize=7)
        ax.set_title(f"{metric} per enemy type")
        ax.grid(axis="y", alpha=0.3)
        paths[f"box_by_type_{metric}.png"] = save_figure(figure,
                                                         out / f"box_by_type_{metric}.png")
    return paths


def claims_markdown(table: Sequence[Mapping[str, Any]]) -> str:
    """Table 5's numbers beside ours, and whether Combined keeps the most health."""
    by = {r["configuration"]: r for r in table}
    lines = ["| Configuration | our reward | our health | thesis reward | thesis health |",
             "|---|---|---|---|---|"]
    for n, r in by.items():
        tr, th = THESIS_TABLE5.get(n, (float("nan"), float("nan")))
        lines.append(f"| {n} | {r['reward']['mean']:.1f} | {r['health']['mean']:.2f} | "
                     f"{tr:.1f} | {th:.2f} |")
    if "Combined" in by:
        h = by["Combined"]["health"]["mean"]
        others = {n: r["health"]["mean"] for n, r in by.items() if n != "Combined"}
        worse = [n for n, v in others.items() if v > h]
        lines.append("")
        lines.append(f"- Combined's mean health {h:.2f} is "
                     + ("at least every other configuration's." if not worse else
                        f"below {', '.join(worse)}'s.") + " " + by["Combined"].get("note", ""))
    return "\n".join(lines) + "\n"


__all__ = [
    "EXP3", "THESIS_TABLE5", "TYPE_GROUPS", "PolicyPick", "best_policy", "claims_markdown",
    "combined_row", "combined_seeds", "combined_tree", "configurations", "exp3_meta",
    "mission_weights",
    "node_for_type", "per_type_markdown", "pick_policy", "run_exp3", "type_candidates",
    "type_node_name", "type_node_names", "type_tree", "write_per_type",
]

"""Experiments 2 and 3 (Sections 5 and 6, Tables 4 and 5) as runnable registries.

    rows = run_exp2("results/exp2", budget="quick")
    rows = run_exp3("results/exp3", budget="quick")

Experiment 2 on `obstacle_arena` (Experiment 1's arena overrides): Figure 22's learning
control-flow node trained (DQN) and with continuous turning (Figure 24, DQN+turn); Experiment
1's "DQN 8 move stop" policy loaded unchanged into both (DQN+reuse, DQN+reuse+turn; trained
here with Experiment 1's machinery when no checkpoint is given); Manual (Figure 21); Random.

Experiment 3 on `mob_rotation`: 2 types (Figure 30), 3 types (Figure 31), No type info (Figure
24, one policy), Observation (one policy observing the enemy type) and Combined (Figure 31 with,
per enemy type, the best policy of all the others by that type's mean health, Observation's
included (its nodes then observe the type), frozen; for the creeper also a policy newly
trained alone, kept if its selection evaluation beats the others' creeper policies).
Missions are drawn with type probabilities proportional to 1 / (Manual's mean mission length
of that type), so each type gets about the same number of ticks (`train.envs.typed`);
Combined's creeper node trains on creeper missions only. Every configuration is evaluated on
`eval_episodes` missions of each type.

The results folders are Experiment 1's (`train.thesis.report`), plus for Experiment 3
`per_type.md`, `per_type.json` and `box_by_type_<metric>.png` (Figures 33-35).
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import jax
import numpy as np

from train.envs.typed import TypedWorlds, inverse_length_weights, rotation_reset, rotation_types
from train.envs.worlds import SimWorlds
from train.nodes.evaluate import EvalResult, evaluate_tree
from train.nodes.learners import NodeLearner
from train.nodes.policies import PolicyError, export_policy, import_policy, retrain_node
from train.nodes.rewards import fight_reward
from train.nodes.trainer import TreeLearningSetup, make_tree_trainer, train_tree
from train.thesis import exp1 as ex
from train.thesis import exp1_trees as tt
from train.thesis import exp23_trees as t2
from train.thesis import report as report

THESIS_TABLE4 = {"DQN": 1912.35, "DQN+turn": 2010.85, "DQN+reuse": 1834.32,
                 "DQN+reuse+turn": 1851.24, "Manual": 1630.4}
"""Table 4's mean rewards."""

THESIS_TABLE5 = {"2 types": (1375.72, 14.06), "3 types": (1539.1, 10.1),
                 "No type info": (730.34, 5.1), "Observation": (1531.68, 12.37),
                 "Combined": (1176.59, 17.38)}
"""Table 5's (mean reward, mean health)."""

REUSE_SOURCE = "DQN 8 move stop"
"""The Experiment 1 configuration whose policy Experiment 2 reuses."""


@dataclass(frozen=True)
class TreeConfiguration:
    """One row of Table 4 or 5: which tree, and how its learning nodes get their policies
    (`kind`: "dqn" trained here, "reuse" loaded, "combined" assembled, "manual", "random")."""

    name: str
    kind: str
    tree: str
    observation: str = "5 obs"
    actions: str = "control"

    @property
    def learned(self) -> bool:
        return self.kind in ("dqn", "reuse", "combined")

    @property
    def slug(self) -> str:
        return re.sub(r"[^a-z0-9]+", "_", self.name.lower()).strip("_")

    def build(self):
        return {
            "control": lambda: t2.control_tree(turn=False),
            "control turn": lambda: t2.control_tree(turn=True),
            "manual": t2.manual_tree2,
            "2 types": lambda: t2.type_tree(2),
            "3 types": lambda: t2.type_tree(3),
            "observation": lambda: t2.control_tree(turn=True, observe_type=True),
        }[self.tree]()


EXP2: tuple[TreeConfiguration, ...] = (
    TreeConfiguration("DQN", "dqn", "control"),
    TreeConfiguration("DQN+turn", "dqn", "control turn"),
    TreeConfiguration("DQN+reuse", "reuse", "control"),
    TreeConfiguration("DQN+reuse+turn", "reuse", "control turn"),
    TreeConfiguration("Manual", "manual", "manual"),
    TreeConfiguration("Random", "random", "control"),
)
"""Table 4's rows in the thesis's order, plus Random (the floor reuse must stay well above)."""

EXP3: tuple[TreeConfiguration, ...] = (
    TreeConfiguration("2 types", "dqn", "2 types"),
    TreeConfiguration("3 types", "dqn", "3 types"),
    TreeConfiguration("No type info", "dqn", "control turn"),
    TreeConfiguration("Observation", "dqn", "observation", "5 obs + enemy type"),
    TreeConfiguration("Combined", "combined", "3 types"),
)
"""Table 5's rows in the thesis's order."""

REGISTRY = {"exp2": EXP2, "exp3": EXP3}


def configurations(experiment: str, names: Sequence[str] | None = None
                   ) -> tuple[TreeConfiguration, ...]:
    if experiment not in REGISTRY:
        raise ex.ExperimentError(f"unknown experiment {experiment!r}; known: {sorted(REGISTRY)}")
    configs = REGISTRY[experiment]
    if names is None:
        return configs
    by_name = {c.name.lower(): c for c in configs}
    out = []
    for n in names:
        key = n.lower().replace("_", " ").strip()
        if key not in by_name:
            raise ex.ExperimentError(f"{experiment}: unknown configuration {n!r}; known: "
                                     f"{[c.name for c in configs]}")
        out.append(by_name[key])
    return tuple(out)


def node_names(config: TreeConfiguration) -> tuple[str, ...]:
    if config.tree in ("2 types", "3 types"):
        return t2.type_node_names(int(config.tree[0]))
    return (t2.CONTROL_NODE,)


def exp2_worlds(**overrides: Any) -> SimWorlds:
    """`obstacle_arena` with Experiment 1's overrides (and `overrides`, e.g. a shorter
    `time_limit` for a notebook's tiny run)."""
    return SimWorlds("obstacle_arena", {**ex.EXP1_OVERRIDES, **overrides})


def exp3_worlds(type_weights: Sequence[float] = (), **overrides: Any) -> TypedWorlds:
    """`mob_rotation` with Experiment 1's overrides (and `overrides`), missions drawn with
    `type_weights` (uniform when empty)."""
    return TypedWorlds("mob_rotation", {**ex.EXP1_OVERRIDES, **overrides},
                       type_weights=tuple(type_weights))


# ---------------------------------------------------------------- results


@dataclass
class TreeResult:
    """One configuration's outcome (duck-types `experiments.ConfigurationResult` for the report);
    `types` gives each evaluation mission's enemy type (Experiment 3)."""

    config: TreeConfiguration
    evaluation: EvalResult
    training_steps: int = 0
    train_seconds: float = 0.0
    curve: dict[str, list[float]] = field(default_factory=dict)
    params: Any = None
    types: np.ndarray | None = None
    note: str = ""

    def per_type(self) -> dict[str, dict]:
        if self.types is None:
            return {}
        out = {}
        for t, name in enumerate(t2.ENEMY_TYPES):
            sel = self.types == t
            if sel.any():
                out[name] = EvalResult(*(np.asarray(v)[sel] for v in self.evaluation)).summary()
        return out

    def row(self) -> dict[str, Any]:
        row = {"configuration": self.config.name, "kind": self.config.kind,
               "observation": None if self.config.kind == "manual" else self.config.observation,
               "actions": None if self.config.kind == "manual" else self.config.actions,
               **self.evaluation.summary(), "training_steps": int(self.training_steps),
               "train_seconds": round(float(self.train_seconds), 1),
               "kills": int(np.sum(self.evaluation.terminated & (self.evaluation.health > 0)))}
        if self.types is not None:
            row["per_type"] = self.per_type()
        if self.note:
            row["note"] = self.note
        return row


@dataclass(frozen=True)
class NodeTraining:
    """How Experiments 2 and 3 train a `*Control` node: Experiment 1's DQN (`dqn_algorithm`)
    with more gradient steps per rollout chunk (there: 4 per `num_worlds x 8` ticks, ~1000 in
    a 131k-tick run of 64 worlds, against the thesis's 25 000), exploration lasting until
    the first missions of the lock-stepped worlds have ended (a mission is ~600 ticks), and
    Table 2's reward scaled by `reward_scale` for learning (+-1000 events against the Huber
    loss's knee at 1). The argmax policy does not depend on the scale; evaluation and curves
    use Table 2's own units."""

    reward_scale: float = 0.01
    gradient_steps: int = 16
    exploration_fraction: float = 0.3

    def __post_init__(self) -> None:
        if not self.reward_scale > 0:
            raise ex.ExperimentError(f"NodeTraining.reward_scale must be > 0, got "
                                     f"{self.reward_scale}")
        if int(self.gradient_steps) < 1:
            raise ex.ExperimentError(f"NodeTraining.gradient_steps must be >= 1, got "
                                     f"{self.gradient_steps}")
        if not 0.0 <= self.exploration_fraction <= 1.0:
            raise ex.ExperimentError(f"NodeTraining.exploration_fraction must be in [0, 1], "
                                     f"got {self.exploration_fraction}")

    def algorithm(self, budget: ex.Budget):
        return ex.dqn_algorithm(budget).replace(gradient_steps=int(self.gradient_steps),
                                                exploration_fraction=self.exploration_fraction)

    def learner(self, budget: ex.Budget) -> NodeLearner:
        """Table 2's reward, learnt from times `reward_scale` (`NodeLearner.reward_scale`, so
        evaluation's softmax "predict" mode reads Q in Table 2's units)."""
        return NodeLearner(self.algorithm(budget), reward=fight_reward,
                           reward_scale=float(self.reward_scale))

EXPERIMENT1_DQN = NodeTraining(reward_scale=1.0, gradient_steps=4, exploration_fraction=0.2)
"""The settings of the earlier 131k (Experiment 2) and 98k (Experiment 3) runs: Table 2's
reward unscaled, 4 gradient steps per chunk, exploration over the first 20%."""


def _setup(tree, worlds, names: Sequence[str], budget: ex.Budget,
           training: NodeTraining = NodeTraining()) -> TreeLearningSetup:
    return TreeLearningSetup(tree=tree, env=worlds,
                             learners={n: training.learner(budget) for n in names},
                             config=budget.tree_config("dqn"), mission_reward=fight_reward)


def _evaluate(trainer_or_tree, params, worlds, n: int, key, typed: bool,
              mode: str = "as_trained"):
    """Evaluation (a trainer's nodes acting as `Budget.eval_mode` says); with `typed`, `n`
    missions of each enemy type."""
    if typed:
        n_types = int(worlds.static.n_mob_types)
        total = n * n_types
        reset = rotation_reset(worlds)
    else:
        total, reset = n, None
    if hasattr(trainer_or_tree, "greedy_params"):
        res = evaluate_tree(trainer_or_tree.tree,
                            ex.evaluation_params(trainer_or_tree, params, mode), worlds,
                            fight_reward, total, key, reset=reset)
    else:
        res = evaluate_tree(trainer_or_tree, params, worlds, fight_reward, total, key,
                            reset=reset)
    return res, (rotation_types(total, n_types) if typed else None)


def _save(out: Path | None, config: TreeConfiguration, trainer, params: Mapping[str, Any]
          ) -> None:
    if out is None:
        return
    ckpt = out / "checkpoints"
    ckpt.mkdir(parents=True, exist_ok=True)
    for name in params:
        slug = re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")
        export_policy(ckpt / f"{config.slug}__{slug}.jbt", trainer, name, params[name],
                      configuration=config.name)


def train_row(config: TreeConfiguration, worlds, budget: ex.Budget, key, out: Path | None,
              progress: bool, typed: bool, training: NodeTraining = NodeTraining()
              ) -> tuple[TreeResult, Any]:
    """Train a configuration's learning nodes, evaluate them, save their policies."""
    setup = _setup(config.build(), worlds, node_names(config), budget, training)
    k_train, k_eval = jax.random.split(key)
    start = time.perf_counter()
    result = train_tree(setup, k_train, progress=progress,
                        log_dir=None if out is None else out / "logs" / config.slug)
    jax.block_until_ready(result.params)
    seconds = time.perf_counter() - start
    ev, types = _evaluate(result.trainer, result.params, worlds, budget.eval_episodes, k_eval,
                          typed, budget.eval_mode)
    _save(out, config, result.trainer, result.params)
    return TreeResult(config, ev, int(result.state.env_steps), seconds,
                      ex._curve(result.history), result.params, types), result.trainer


def fixed_row(config: TreeConfiguration, worlds, n: int, key, typed: bool) -> TreeResult:
    """Evaluate Manual (Figure 21) or Random (uniform `*Control`)."""
    tree = tt.compile_fight_tree(config.build(), worlds.params, worlds.static)
    ev, types = _evaluate(tree, None, worlds, n, key, typed)
    return TreeResult(config, ev, types=types)


def _log(progress: bool):
    def log(r: TreeResult) -> None:
        if progress:
            s = r.evaluation.summary()
            print(f"{r.config.name:>16}: reward {s['reward']['mean']:9.1f}  health "
                  f"{s['health']['mean']:5.1f}  steps {s['steps']['mean']:6.1f}  "
                  f"({r.training_steps} training ticks, {r.train_seconds:.0f} s)", flush=True)
    return log


# ---------------------------------------------------------------- Experiment 2


def reuse_checkpoint(out: Path, budget: ex.Budget, key, progress: bool) -> Path:
    """Train Experiment 1's "DQN 8 move stop" with its own runner (its arena) into
    `out/exp1_source/` (unless there already) and return the policy file."""
    source = ex.configuration(REUSE_SOURCE)
    path = out / "exp1_source" / "checkpoints" / f"{source.slug}.jbt"
    if path.exists():  # an earlier run of this folder trained it already
        return path
    ex.train_configuration(source, budget, key, ex.exp1_worlds(), out / "exp1_source", progress)
    return path


def run_exp2(out_dir: str | Path, budget: str | ex.Budget = "full",
             configs: Sequence[str] | None = None, seed: int = 0,
             checkpoint: str | Path | None = None, progress: bool = True,
             command: str | None = None, training: NodeTraining = NodeTraining()
             ) -> list[dict[str, Any]]:
    """Run Experiment 2 and write its results folder; returns the table rows. The reused
    policy (trained by Experiment 1's runner unless `checkpoint` is given) keeps Experiment 1's
    settings; the nodes trained here use `training`."""
    budget = ex.budget_of(budget)
    chosen = configurations("exp2", configs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    worlds = exp2_worlds()
    k_source, k_rows = jax.random.split(jax.random.key(seed))
    if checkpoint is None and any(c.kind == "reuse" for c in chosen):
        checkpoint = reuse_checkpoint(out, budget, k_source, progress)
    log, results = _log(progress), []
    for config, k in zip(chosen, jax.random.split(k_rows, len(chosen)), strict=True):
        if config.kind == "dqn":
            r, _ = train_row(config, worlds, budget, k, out, progress, typed=False,
                             training=training)
        elif config.kind == "reuse":
            trainer = make_tree_trainer(_setup(config.build(), worlds, (t2.CONTROL_NODE,),
                                               budget))
            params = {t2.CONTROL_NODE: import_policy(checkpoint, trainer, t2.CONTROL_NODE)}
            ev, _ = _evaluate(trainer, params, worlds, budget.eval_episodes, k, False,
                              budget.eval_mode)
            r = TreeResult(config, ev, params=params,
                           note=f"policy of Experiment 1's {REUSE_SOURCE!r}, not retrained")
        else:
            r = fixed_row(config, worlds, budget.eval_episodes, k, typed=False)
        log(r)
        results.append(r)
    report.write_results(out, results, exp2_meta(budget, seed, checkpoint, command, training))
    return [r.row() for r in results]


# ---------------------------------------------------------------- Experiment 3


def mission_weights(n: int, key: jax.Array) -> tuple[tuple[float, ...], list[float]]:
    """(type probabilities, Manual's mean mission length per type) for `TypedWorlds`."""
    worlds = exp3_worlds()
    tree = tt.compile_fight_tree(t2.manual_tree2(), worlds.params, worlds.static)
    ev, types = _evaluate(tree, None, worlds, n, key, typed=True)
    lengths = [float(np.mean(ev.steps[types == t])) for t in range(len(t2.ENEMY_TYPES))]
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


def type_candidates(results: Sequence[TreeResult], enemy: str) -> list[PolicyPick]:
    """Every trained configuration's policy for `enemy` (the node that fights it), scored by
    that configuration's evaluation missions of `enemy`."""
    out = []
    for r in results:
        if r.config.kind != "dqn" or r.params is None or r.types is None:
            continue
        if r.config.tree in ("2 types", "3 types"):
            node = t2.node_for_type(int(r.config.tree[0]), enemy)
        else:
            node = t2.CONTROL_NODE
        s = r.per_type()[enemy]
        out.append(PolicyPick(r.config.name, node, r.params[node],
                              r.config.tree == "observation", float(s["health"]["mean"]),
                              float(s["reward"]["mean"])))
    return out


def pick_policy(candidates: Sequence[PolicyPick], enemy: str) -> PolicyPick:
    """The candidate with the best mean health on `enemy`, then the best mean reward (the
    first listed on a tie)."""
    if not candidates:
        raise ex.ExperimentError(f"Combined needs at least one trained configuration (2 types, "
                                 f"3 types, No type info or Observation) run before it, to pick "
                                 f"its {enemy} policy from")
    best = candidates[0]
    for c in candidates[1:]:
        if c.score > best.score:
            best = c
    return best


def best_policy(results: Sequence[TreeResult], enemy: str) -> PolicyPick:
    """`pick_policy` over every trained configuration in `results` (Observation included)."""
    return pick_policy(type_candidates(results, enemy), enemy)


def combined_tree(picks: Mapping[str, PolicyPick]):
    """Figure 31 whose per-type nodes observe the enemy type where their picked policy does."""
    return t2.type_tree(3, observe_type=frozenset(e for e, p in picks.items()
                                                  if p.observes_type))


def combined_row(config: TreeConfiguration, done: Sequence[TreeResult], budget: ex.Budget,
                 key, out: Path | None, progress: bool,
                 training: NodeTraining = NodeTraining(),
                 world_overrides: Mapping[str, Any] | None = None) -> TreeResult:
    """Combined: per enemy type the best policy of `done` by that type's mean health (then
    reward), frozen; for the creeper, first a policy trained alone on creeper missions, kept
    when its selection evaluation (its own key, creeper missions) beats the others' creeper
    policies. The assembled tree is evaluated on a third key (`world_overrides` go to
    `exp3_worlds`)."""
    picks = {e: best_policy(done, e) for e in ("skeleton", "zombie")}
    creeper = t2.node_for_type(3, "creeper")
    extra = dict(world_overrides or {})
    creeper_worlds = exp3_worlds((0.0, 0.0, 1.0), **extra)  # only the creeper node learns
    names = t2.type_node_names(3)
    setup = _setup(combined_tree(picks), creeper_worlds, names, budget, training)
    frozen = {t2.node_for_type(3, e): p.params for e, p in picks.items()}
    k_train, k_select, k_eval = jax.random.split(key, 3)
    start = time.perf_counter()
    result = retrain_node(setup, creeper, frozen, k_train, progress=progress,
                          log_dir=None if out is None else out / "logs" / config.slug)
    jax.block_until_ready(result.params)
    seconds = time.perf_counter() - start
    sel, _ = _evaluate(result.trainer, result.params, creeper_worlds, budget.eval_episodes,
                       k_select, False, budget.eval_mode)
    s = sel.summary()
    new = PolicyPick("Combined (new)", creeper, result.params[creeper], False,
                     float(s["health"]["mean"]), float(s["reward"]["mean"]))
    picks["creeper"] = pick_policy([new, *type_candidates(done, "creeper")], "creeper")
    worlds = exp3_worlds(**extra)
    final = _setup(combined_tree(picks), worlds, names, budget, training)
    trainer = make_tree_trainer(final)
    params = {t2.node_for_type(3, e): p.params for e, p in picks.items()}
    ev, types = _evaluate(trainer, params, worlds, budget.eval_episodes, k_eval, True,
                          budget.eval_mode)
    _save(out, config, trainer, params)
    note = "; ".join(f"{e}: {p.describe()}" for e, p in picks.items() if e != "creeper")
    note += ("; creeper: " + ("newly trained alone (others frozen, creeper missions only), "
                              f"selection health {new.health:.2f}" if picks["creeper"] is new
                              else f"{picks['creeper'].describe()}, over the newly trained "
                                   f"creeper policy (selection health {new.health:.2f})"))
    note += "; scores are each source's own per-type evaluation"
    return TreeResult(config, ev, int(result.state.env_steps), seconds,
                      ex._curve(result.history), params, types, note)


def run_exp3(out_dir: str | Path, budget: str | ex.Budget = "full",
             configs: Sequence[str] | None = None, seed: int = 0, progress: bool = True,
             command: str | None = None, steps_factor: int = 3,
             sampling: str = "inverse length", training: NodeTraining = NodeTraining()
             ) -> list[dict[str, Any]]:
    """Run Experiment 3 and write its results folder; returns the table rows. Each trained
    configuration gets `steps_factor` x the budget's ticks (the thesis: 75 000 = 3 x 25 000);
    `sampling` is "inverse length" (see the module docstring) or "rotation" (uniform types)."""
    budget = ex.budget_of(budget)
    chosen = configurations("exp3", configs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    k_weights, k_rows = jax.random.split(jax.random.key(seed))
    if sampling == "inverse length":
        weights, lengths = mission_weights(budget.eval_episodes, k_weights)
    elif sampling == "rotation":
        weights, lengths = (1 / 3, 1 / 3, 1 / 3), None
    else:
        raise ex.ExperimentError(f"sampling must be 'inverse length' or 'rotation', got "
                                 f"{sampling!r}")
    worlds = exp3_worlds(weights)
    long_budget = replace(budget, total_steps=budget.total_steps * steps_factor)
    log, results = _log(progress), []
    for config, k in zip(chosen, jax.random.split(k_rows, len(chosen)), strict=True):
        if config.kind == "combined":
            r = combined_row(config, results, budget, k, out, progress, training)
        else:
            r, _ = train_row(config, worlds, long_budget, k, out, progress, typed=True,
                             training=training)
        log(r)
        results.append(r)
    report.write_results(out, results, exp3_meta(budget, seed, command, steps_factor, sampling,
                                                 weights, lengths, training))
    write_per_type(out, results)
    return [r.row() for r in results]


def exp2_meta(budget: ex.Budget, seed: int, checkpoint: Any, command: str | None,
              training: NodeTraining = NodeTraining()) -> dict:
    """table.json's header for Experiment 2."""
    return {"experiment": "exp2", "scenario": "obstacle_arena",
            "overrides": dict(ex.EXP1_OVERRIDES), "budget": budget.__dict__,
            "node_training": asdict(training), "seed": seed,
            "reused_checkpoint": None if checkpoint is None else str(checkpoint),
            "command": command}


def exp3_meta(budget: ex.Budget, seed: int, command: str | None, steps_factor: int,
              sampling: str, weights: Sequence[float], lengths: Sequence[float] | None,
              training: NodeTraining = NodeTraining()) -> dict:
    """table.json's header for Experiment 3."""
    return {"experiment": "exp3", "scenario": "mob_rotation",
            "overrides": dict(ex.EXP1_OVERRIDES), "budget": budget.__dict__,
            "node_training": asdict(training),
            "steps_factor": steps_factor, "sampling": sampling,
            "type_weights": dict(zip(t2.ENEMY_TYPES, weights, strict=True)),
            "manual_mission_length": None if lengths is None
            else dict(zip(t2.ENEMY_TYPES, lengths, strict=True)),
            "seed": seed, "command": command}


def per_type_markdown(results: Sequence[TreeResult]) -> str:
    """Per enemy type: one Table 5-form table."""
    parts = []
    for enemy in t2.ENEMY_TYPES:
        rows = [{"configuration": r.config.name, **r.per_type()[enemy],
                 "training_steps": r.training_steps} for r in results if r.types is not None]
        parts.append(report.table_markdown(rows, f"{enemy}: evaluation missions"))
    return "\n".join(parts)


def write_per_type(out: Path, results: Sequence[TreeResult]) -> dict[str, Path]:
    """per_type.md, per_type.json and box_by_type_<metric>.png (Figures 33-35)."""
    from train.io.plots import new_figure, save_figure

    paths = {"per_type.md": out / "per_type.md", "per_type.json": out / "per_type.json"}
    paths["per_type.md"].write_text(per_type_markdown(results))
    paths["per_type.json"].write_text(json.dumps(
        {r.config.name: r.per_type() for r in results}, indent=2) + "\n")
    n_types = len(t2.ENEMY_TYPES)
    for metric in report.METRICS:
        figure, ax = new_figure(max(7.0, 1.2 * len(results) * n_types / 2), 4.5)
        data, positions, labels = [], [], []
        for i, r in enumerate(results):
            for t in range(n_types):
                data.append(np.asarray(getattr(r.evaluation, metric), np.float64)[r.types == t])
                positions.append(i * (n_types + 1) + t)
                labels.append(f"{r.config.name}\n{t2.ENEMY_TYPES[t]}")
        ax.boxplot(data, positions=positions, showmeans=True)
        ax.set_xticks(positions, labels, rotation=70, ha="right", fontsize=7)
        ax.set_title(f"{metric} per enemy type")
        ax.grid(axis="y", alpha=0.3)
        paths[f"box_by_type_{metric}.png"] = save_figure(figure,
                                                         out / f"box_by_type_{metric}.png")
    return paths


def claims_markdown(experiment: str, rows: Sequence[Mapping[str, Any]]) -> str:
    """What issue 6 asks to show, checked on the rows (and the thesis's numbers beside ours)."""
    by = {r["configuration"]: r for r in rows}
    mean = {n: r["reward"]["mean"] for n, r in by.items()}
    lines = []
    if experiment == "exp2":
        lines += [report.ordering_markdown(rows, THESIS_TABLE4)]
        for n in ("DQN+reuse", "DQN+reuse+turn"):
            new = n.replace("+reuse", "")
            if n in mean and "Random" in mean and new in mean:
                lines.append(f"- {n}: {mean[n]:.1f} against Random {mean['Random']:.1f} and the "
                             f"newly trained {new} {mean[new]:.1f}.")
        if "Manual" in mean:
            for n in ("DQN", "DQN+turn"):
                if n in mean:
                    verdict = "reaches" if mean[n] >= mean["Manual"] else "does not reach"
                    lines.append(f"- {n} {verdict} Manual's mean reward ({mean[n]:.1f} vs "
                                 f"{mean['Manual']:.1f}).")
    else:
        lines += ["| Configuration | our reward | our health | thesis reward | thesis health |",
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


def write_benchmarks_section(experiment: str, out: Path, note: str = "") -> str:
    """Put the results folder's tables and claims (and `note`) into BENCHMARKS.md (section
    `experiment`)."""
    import importlib.util

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "_report.py"
    spec = importlib.util.spec_from_file_location("_report", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    meta = json.loads((Path(out) / "table.json").read_text())
    rows = meta["rows"]
    title = {"exp2": "Experiment 2 (Table 4)", "exp3": "Experiment 3 (Table 5)"}[experiment]
    md = (f"## {title}, `{meta.get('command')}`\n\n"
          f"Scenario `{meta.get('scenario')}` with overrides `{meta.get('overrides')}`; budget "
          f"`{meta.get('budget')}`; node training `{meta.get('node_training')}`.\n\n"
          + report.table_markdown(rows) + "\n"
          + claims_markdown(experiment, rows))
    if experiment == "exp3":
        md += (f"\nMission sampling: {meta.get('sampling')}, type weights "
               f"{meta.get('type_weights')} (Manual's mean mission lengths "
               f"{meta.get('manual_mission_length')}).\n\n"
               + (Path(out) / "per_type.md").read_text())
    if note:
        md += "\n" + note.strip() + "\n"
    bench.write_section(experiment, md)
    return md


__all__ = [
    "EXP2", "EXP3", "THESIS_TABLE4", "PolicyPick", "best_policy", "combined_row",
    "combined_tree", "pick_policy", "type_candidates", "fixed_row", "train_row", "exp2_meta",
    "exp3_meta", "THESIS_TABLE5", "claims_markdown",
    "write_benchmarks_section", "REGISTRY", "REUSE_SOURCE", "PolicyError", "TreeConfiguration",
    "TreeResult", "configurations", "exp2_worlds", "exp3_worlds", "mission_weights",
    "EXPERIMENT1_DQN", "NodeTraining", "node_names", "per_type_markdown", "reuse_checkpoint",
    "run_exp2", "run_exp3",
    "write_per_type",
]

"""What Experiments 2 and 3 share: a configuration of a tree (`TreeConfiguration`), its result
(`TreeResult`), how its `*Control` nodes train (`NodeTraining`), and training (`train_row`) or
evaluating (`fixed_row`) one row of Table 4 or 5."""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import numpy as np

from jaxbt import Node
from train.envs.typed import rotation_reset, rotation_types
from train.nodes.evaluate import EvalResult, evaluate_tree, shared_evaluators
from train.nodes.learners import NodeLearner
from train.nodes.policies import export_policy
from train.nodes.seeds import (
    evaluate_seeds,
    pool_evaluations,
    seed_path,
    split_keys,
    take_seed,
    train_seeds,
    unpool,
)
from train.nodes.trainer import TreeLearningSetup
from train.thesis import report
from train.thesis.budgets import Budget, ExperimentError
from train.thesis.exp1 import (
    EXP1_TEMPERATURE,
    as_seed_keys,
    dqn_algorithm,
    evaluation_params,
    fight_validation,
    seeds_curve,
    validation_json,
)
from train.thesis.leaves import ENEMY_TYPES, compile_fight_tree
from train.thesis.rewards import fight_reward


@dataclass(frozen=True)
class TreeConfiguration:
    """One row of Table 4 or 5: which tree (`tree` names it, `make` builds it, `nodes` are its
    learning nodes), and how its learning nodes get their policies (`kind`: "dqn" trained here,
    "reuse" loaded, "combined" assembled, "manual", "random")."""

    name: str
    kind: str
    tree: str
    observation: str = "5 obs"
    actions: str = "control"
    make: Callable[[], Node] | None = field(default=None, compare=False, repr=False)
    nodes: tuple[str, ...] = ()

    @property
    def learned(self) -> bool:
        return self.kind in ("dqn", "reuse", "combined")

    @property
    def slug(self) -> str:
        return re.sub(r"[^a-z0-9]+", "_", self.name.lower()).strip("_")

    def build(self) -> Node:
        if self.make is None:
            raise ExperimentError(f"configuration {self.name!r} has no tree builder")
        return self.make()


def select(configs: Sequence[TreeConfiguration], experiment: str,
           names: Sequence[str] | None = None) -> tuple[TreeConfiguration, ...]:
    """The named configurations (case-insensitive, '_' = ' '), or all of them."""
    if names is None:
        return tuple(configs)
    by_name = {c.name.lower(): c for c in configs}
    out = []
    for n in names:
        key = n.lower().replace("_", " ").strip()
        if key not in by_name:
            raise ExperimentError(f"{experiment}: unknown configuration {n!r}; known: "
                                  f"{[c.name for c in configs]}")
        out.append(by_name[key])
    return tuple(out)


# ---------------------------------------------------------------- results


@dataclass
class TreeResult:
    """One configuration's outcome (duck-types `exp1.ConfigurationResult` for the report);
    `types` gives each evaluation mission's enemy type (Experiment 3). `evaluation` and
    `types` pool the `seeds` seeds' missions (seed-major); `params` is the first seed's,
    `all_params` every seed's with a leading seed axis."""

    config: TreeConfiguration
    evaluation: EvalResult
    training_steps: int = 0
    train_seconds: float = 0.0
    curve: dict[str, Any] = field(default_factory=dict)
    params: Any = None
    types: np.ndarray | None = None
    note: str = ""
    seeds: int = 1
    all_params: Any = None
    validation: dict[str, Any] | None = None

    def seed(self, index: int) -> TreeResult:
        """Seed `index` of this row alone (its missions, types and parameters)."""
        if not 0 <= index < self.seeds:
            raise ExperimentError(f"{self.config.name}: no seed {index} (it has {self.seeds})")
        types = None if self.types is None else np.split(np.asarray(self.types),
                                                         self.seeds)[index]
        params = (self.params if self.all_params is None and index == 0 else
                  None if self.all_params is None else take_seed(self.all_params, index))
        return TreeResult(self.config, unpool(self.evaluation, self.seeds)[index],
                          self.training_steps, self.train_seconds, {}, params, types, self.note)

    def per_type(self) -> dict[str, dict]:
        if self.types is None:
            return {}
        out = {}
        for t, name in enumerate(ENEMY_TYPES):
            sel = self.types == t
            if sel.any():
                out[name] = EvalResult(*(np.asarray(v)[sel] for v in self.evaluation)).summary()
        return out

    def row(self) -> dict[str, Any]:
        row = report.fight_row(self.config, self.evaluation, self.training_steps,
                               self.train_seconds, self.seeds, self.validation)
        if self.types is not None:
            row["per_type"] = self.per_type()
        if self.note:
            row["note"] = self.note
        return row


@dataclass(frozen=True)
class NodeTraining:
    """How Experiments 2 and 3 train a `*Control` node: Experiment 1's DQN (`dqn_algorithm`)
    with more gradient steps per rollout chunk (Experiment 1's few per chunk leave a short run
    far fewer updates than the thesis's one per tick), exploration lasting until the first
    missions of the lock-stepped worlds have ended, and Table 2's reward scaled by
    `reward_scale` for learning (+-1000 events against the Huber loss's knee at 1). The argmax
    policy does not depend on the scale; evaluation and curves use Table 2's own units."""

    reward_scale: float = 0.01
    gradient_steps: int = 16
    exploration_fraction: float = 0.3

    def __post_init__(self) -> None:
        if not self.reward_scale > 0:
            raise ExperimentError(f"NodeTraining.reward_scale must be > 0, got "
                                  f"{self.reward_scale}")
        if int(self.gradient_steps) < 1:
            raise ExperimentError(f"NodeTraining.gradient_steps must be >= 1, got "
                                  f"{self.gradient_steps}")
        if not 0.0 <= self.exploration_fraction <= 1.0:
            raise ExperimentError(f"NodeTraining.exploration_fraction must be in [0, 1], "
                                  f"got {self.exploration_fraction}")

    def algorithm(self, budget: Budget):
        return dqn_algorithm(budget).replace(gradient_steps=int(self.gradient_steps),
                                             exploration_fraction=self.exploration_fraction)

    def learner(self, budget: Budget) -> NodeLearner:
        """Table 2's reward, learnt from times `reward_scale` (`NodeLearner.reward_scale`, so
        evaluation's softmax "predict" mode reads Q in Table 2's units)."""
        return NodeLearner(self.algorithm(budget), reward=fight_reward,
                           reward_scale=float(self.reward_scale))


EXPERIMENT1_DQN = NodeTraining(reward_scale=1.0, gradient_steps=4, exploration_fraction=0.2)
"""The settings of the earlier Experiment 2 and 3 runs (the benchmark report): Table 2's reward
unscaled, 4 gradient steps per chunk, exploration over the first 20%."""


# ---------------------------------------------------------------- one row


def setup(tree: Node, worlds, names: Sequence[str], budget: Budget,
          training: NodeTraining = NodeTraining()) -> TreeLearningSetup:
    """A tree with a `training` learner for each of its learning nodes `names`."""
    return TreeLearningSetup(tree=tree, env=worlds,
                             learners={n: training.learner(budget) for n in names},
                             config=budget.tree_config("dqn"), mission_reward=fight_reward)


def tick_params(trainer, params: Mapping[str, Any], mode: str = "as_trained"
                ) -> dict[str, Any]:
    """How Experiments 2 and 3 evaluate trained nodes (`Budget.eval_mode`): as Experiment 1
    does, mode "predict" sampling the DQN nodes' softmax at `EXP1_TEMPERATURE`, one tick of
    Table 2's reward. These nodes learn that reward too, so the rule that reads their Q-values
    is the same, in the same units, in every fighting experiment."""
    return evaluation_params(trainer, params, mode, EXP1_TEMPERATURE)


def missions(worlds, n: int, typed: bool) -> tuple[int, Any, np.ndarray | None]:
    """The missions a row plays: `n`, or with `typed` `n` of each enemy type in rotation;
    returns their number, the reset that draws them (None: the worlds' own) and their types."""
    if not typed:
        return n, None, None
    total = n * int(worlds.static.n_mob_types)
    return total, rotation_reset(worlds), rotation_types(total, int(worlds.static.n_mob_types))


def evaluate(trainer_or_tree, params, worlds, n: int, key, typed: bool,
             mode: str = "as_trained") -> tuple[EvalResult, np.ndarray | None]:
    """Evaluation (a trainer's nodes acting as `tick_params` says, or a compiled tree);
    with `typed`, `n` missions of each enemy type (and their types)."""
    total, reset, types = missions(worlds, n, typed)
    if hasattr(trainer_or_tree, "greedy_params"):
        res = evaluate_tree(trainer_or_tree.tree,
                            tick_params(trainer_or_tree, params, mode), worlds,
                            fight_reward, total, key, reset=reset)
    else:
        res = evaluate_tree(trainer_or_tree, params, worlds, fight_reward, total, key,
                            reset=reset)
    return res, types


def evaluate_all(trainer, params, worlds, n: int, key, typed: bool, mode: str = "as_trained",
                 evaluators=None) -> tuple[EvalResult, np.ndarray | None]:
    """`evaluate` of every seed of `params` (a leading seed axis) on the same missions,
    pooled seed-major (with the types repeated per seed); through `evaluators`
    (`shared_evaluators` of `worlds` with `missions`' reset) when given."""
    total, reset, types = missions(worlds, n, typed)
    tick = jax.vmap(lambda p: tick_params(trainer, p, mode))(params)
    run = None if evaluators is None else evaluators(trainer.tree, total)
    evaluations = evaluate_seeds(trainer.tree, tick, worlds, fight_reward, total, key,
                                 reset=reset, evaluate=run)
    return pool_evaluations(evaluations), (None if types is None
                                           else np.tile(types, len(evaluations)))


def save_policies(out: Path | None, config: TreeConfiguration, trainer,
                  params: Mapping[str, Any], seed: int = 0) -> None:
    """Each learning node's policy into `out/checkpoints/<configuration>__<node>.jbt` (seed
    `seed`'s: `train.nodes.seeds.seed_path`)."""
    if out is None:
        return
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    for name in params:
        export_policy(policy_path(out, config, name, seed), trainer, name, params[name],
                      configuration=config.name)


def policy_path(out: Path, config: TreeConfiguration, node: str, seed: int = 0) -> Path:
    """Where `save_policies` puts a configuration's node policy (of seed `seed`)."""
    slug = re.sub(r"[^a-z0-9]+", "_", node.lower()).strip("_")
    return seed_path(out / "checkpoints" / f"{config.slug}__{slug}.jbt", seed)


def train_row(config: TreeConfiguration, worlds, budget: Budget, key, out: Path | None,
              progress: bool, typed: bool, training: NodeTraining = NodeTraining()
              ) -> tuple[TreeResult, Any]:
    """Train a configuration's learning nodes, evaluate them, save their policies. `key` is
    one key or stacked seed keys (`train.nodes.seeds`): the seeds train together and are
    evaluated on the first seed's missions."""
    s = setup(config.build(), worlds, config.nodes, budget, training)
    keys = split_keys(as_seed_keys(key), 2)
    k_train, k_eval = keys[:, 0], keys[0, 1]
    total, reset, _ = missions(worlds, budget.validation_episodes, typed)
    evaluators = shared_evaluators(worlds, fight_reward, reset=reset)  # validation's, table's
    validation = fight_validation(budget, k_eval, total, reset, evaluators)
    start = time.perf_counter()
    result = train_seeds(s, k_train, progress=progress,
                         log_dir=None if out is None else out / "logs" / config.slug,
                         validation=validation)
    jax.block_until_ready(result.params)
    seconds = time.perf_counter() - start
    ev, types = evaluate_all(result.trainer, result.params, worlds, budget.eval_episodes,
                             k_eval, typed, budget.eval_mode, evaluators)
    for i in range(result.seeds):
        save_policies(out, config, result.trainer, result.seed_params(i), i)
    validation = validation_json(result.validation, budget,
                                 result.trainer.config.steps_per_update)
    return TreeResult(config, ev, int(result.state.env_steps[0]), seconds,
                      seeds_curve(result.histories), result.seed_params(0), types,
                      seeds=result.seeds, all_params=result.params,
                      validation=validation), result.trainer


def fixed_row(config: TreeConfiguration, worlds, n: int, key, typed: bool) -> TreeResult:
    """Evaluate a tree without learning (Manual, or Random's uniform `*Control`)."""
    tree = compile_fight_tree(config.build(), worlds.params, worlds.static)
    ev, types = evaluate(tree, None, worlds, n, key, typed)
    return TreeResult(config, ev, types=types)


def printer(progress: bool) -> Callable[[TreeResult], None]:
    """Print a row's summary line (when `progress`)."""
    def log(r: TreeResult) -> None:
        if progress:
            s = r.evaluation.summary()
            print(f"{r.config.name:>16}: reward {s['reward']['mean']:9.1f}  health "
                  f"{s['health']['mean']:5.1f}  steps {s['steps']['mean']:6.1f}  "
                  f"({r.training_steps} training ticks, {r.train_seconds:.0f} s)", flush=True)
    return log


__all__ = [
    "EXPERIMENT1_DQN", "NodeTraining", "TreeConfiguration", "TreeResult", "evaluate",
    "evaluate_all", "fixed_row", "missions", "policy_path", "printer", "save_policies",
    "select", "setup",
    "tick_params", "train_row",
]

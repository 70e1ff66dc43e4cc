"""How long the experiments' learned configurations train, and how they are evaluated.

    budget = budget_of("quick")   # or a Budget, or replace_budget("quick", total_steps=...)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from train.nodes.trainer import TreeConfig
from train.nodes.validation import ValidationError, ValidationSchedule

EVAL_MODES = ("predict", "as_trained", "greedy")


class ExperimentError(ValueError):
    """An unknown experiment, configuration or budget, or settings that cannot work."""


@dataclass(frozen=True)
class Budget:
    """How long each learned configuration trains, and how it is evaluated.

    `total_steps` world ticks summed over `num_worlds` worlds (the thesis: 25 000 ticks of one
    world), then `eval_episodes` evaluation missions (the thesis: 50). `eval_mode` is how a
    learned node acts in them: "predict" (the default, after Stable-Baselines 2's
    `predict(deterministic=False)`: DQN samples the softmax of its Q-values in reward units, at
    `EXP1_TEMPERATURE` (one tick's reward) in Experiments 1-3 and `PREDICT_TEMPERATURE`
    elsewhere, PPO samples its policy; SB2's own default for DQN is argmax, its early releases
    acted epsilon-greedily, and the thesis does not say which it used: we sample because the
    5 obs and continuous observations hide whether attack is held, see the benchmark report),
    "as_trained" (DQN epsilon-greedy at its final epsilon, PPO sampling) or "greedy" (argmax; a
    deterministic policy can lock into a state it never leaves, and a 5 obs DQN policy does
    here: see README).

    `validation_episodes` > 0 also plays that many validation missions (their own key) after
    every `validation_every`-th chunk of the run's last `1 - validation_start`, and each seed
    keeps the parameters that scored best there (`train.nodes.validation`); 0 keeps the
    parameters the run ends with. Experiment 4 plays as many house missions as its table
    (`exp4.house_validation`): one lasts up to thousands of ticks.

    `retries` > 0 (with validation) trains a seed again from a fresh key, up to that many
    times, while its best validation score stays below its experiment's bar (Experiments 1 and
    2: `exp1.STALLED_SCORE`; the others do not retry); each seed keeps its best-validated attempt
    (`train.nodes.validation.Retry`). A DQN seed that has learnt to survive without killing
    stays there however long it trains (docs/results.md, "Session 21").
    """

    total_steps: int = 2_000_000
    num_worlds: int = 256
    dqn_rollout_steps: int = 8
    ppo_rollout_steps: int = 32
    updates_per_call: int = 8
    eval_episodes: int = 50
    pool_size: int = 256
    eval_mode: str = "predict"
    validation_episodes: int = 0
    validation_every: int = 4
    validation_start: float = 0.5
    retries: int = 0

    def __post_init__(self) -> None:
        for f in ("total_steps", "num_worlds", "dqn_rollout_steps", "ppo_rollout_steps",
                  "updates_per_call", "eval_episodes", "pool_size"):
            if int(getattr(self, f)) < 1:
                raise ExperimentError(f"Budget.{f} must be >= 1, got {getattr(self, f)}")
        if int(self.retries) < 0:
            raise ExperimentError(f"Budget.retries must be >= 0, got {self.retries}")
        if int(self.validation_episodes) < 0:
            raise ExperimentError(f"Budget.validation_episodes must be >= 0, got "
                                  f"{self.validation_episodes}")
        try:
            self.validation_schedule()
        except ValidationError as e:
            raise ExperimentError(f"Budget: {e}") from None
        if self.eval_mode not in EVAL_MODES:
            raise ExperimentError(f"Budget.eval_mode must be one of {EVAL_MODES}, got "
                                  f"{self.eval_mode!r}")

    def validation_schedule(self) -> ValidationSchedule:
        return ValidationSchedule(self.validation_every, self.validation_start)

    def tree_config(self, kind: str) -> TreeConfig:
        """The tree run's settings for a DQN or PPO node, total steps rounded down to whole
        calls of `updates_per_call` updates."""
        rollout = self.dqn_rollout_steps if kind == "dqn" else self.ppo_rollout_steps
        per_call = self.num_worlds * rollout * self.updates_per_call
        calls = max(self.total_steps // per_call, 1)
        return TreeConfig(num_worlds=self.num_worlds, rollout_steps=rollout,
                          total_steps=calls * per_call, updates_per_call=self.updates_per_call,
                          pool_size=self.pool_size)


VALIDATED = {"validation_episodes": 50, "validation_every": 2, "validation_start": 0.5,
             "retries": 2}
"""What the training budgets validate with: 50 missions after every other chunk of the run's
second half (docs/results.md, "Session 17": a seed's policy still swings there), and up to two
more runs for a seed that validates below its bar (docs/results.md, "Session 22")."""

BUDGETS: dict[str, Budget] = {
    "full": Budget(**VALIDATED),
    "quick": Budget(total_steps=262_144, num_worlds=128, updates_per_call=8, pool_size=128,
                    **VALIDATED),
    "demo": Budget(total_steps=524_288, num_worlds=128, updates_per_call=8, pool_size=128,
                   **VALIDATED),
    "tiny": Budget(total_steps=4096, num_worlds=16, dqn_rollout_steps=4, ppo_rollout_steps=8,
                   updates_per_call=4, eval_episodes=4, pool_size=16),
}
"""'full': 80x the thesis's 25 000 ticks per configuration; 'quick': 10x the thesis, over 128
worlds, for a row in minutes; 'demo' (`jaxbt demo`, one DQN row): twice 'quick', enough for the
DQN 5 obs row to beat Manual (time and scores: the benchmark report); 'tiny': for tests (no
validation). The others keep each seed's best parameters on validation missions (`VALIDATED`)."""


def budget_of(budget: str | Budget) -> Budget:
    if isinstance(budget, Budget):
        return budget
    if budget not in BUDGETS:
        raise ExperimentError(f"unknown budget {budget!r}; known: {sorted(BUDGETS)}")
    return BUDGETS[budget]


def replace_budget(budget: str | Budget, **changes: Any) -> Budget:
    """A budget with some fields changed (e.g. total_steps from the command line)."""
    return replace(budget_of(budget), **changes)


__all__ = ["BUDGETS", "EVAL_MODES", "VALIDATED", "Budget", "ExperimentError", "budget_of",
           "replace_budget"]

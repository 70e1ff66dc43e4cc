"""Scoring the parameters on held-out missions during training, and keeping each seed's best.

A DQN node's missions can swing between winning and losing phases until the end of its run
(docs/results.md), so the parameters a run ends with are one point of a curve that is still
moving. As stable-baselines' `EvalCallback` does, `BestParams` plays validation missions (their
own key, never the test missions) at the chunks a `ValidationSchedule` names and keeps, per
seed, the parameters that scored best; the table then plays those on the test missions.

    schedule = ValidationSchedule(every=4, start=0.5)
    result = train_seeds(setup, keys, validation=Validation(make_score, schedule))
    result.params                 # each seed's best-scoring parameters
    result.final_params           # each seed's parameters at the end of the run
    result.validation.scores      # (validations, seeds)

With `Validation(..., retry=Retry(below=0.0, attempts=2))`, a seed whose best validation score
stays below `below` once its run ends trains again from a fresh key derived from its own
(`retry_keys`), up to `attempts` more times, and keeps its best-scoring attempt. The decision
reads only that seed's validation missions, so seeds stay independent draws of one procedure.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np

from train.io.checkpoint import load_checkpoint, read_checkpoint_info, save_checkpoint

BEST_NAME = "best.jbt"
"""Where `train_seeds` keeps the best parameters so far, beside the run's checkpoint."""

Score = Callable[[Any], np.ndarray]
"""Parameters with a leading seed axis -> one score per seed (higher is better)."""


class ValidationError(ValueError):
    """A validation schedule or score that cannot work."""


@dataclass(frozen=True)
class ValidationSchedule:
    """Validate after every `every`-th chunk counted back from the last (which is always
    validated), from the chunk at fraction `start` of the run on."""

    every: int = 4
    start: float = 0.5

    def __post_init__(self) -> None:
        if isinstance(self.every, bool) or int(self.every) != self.every or self.every < 1:
            raise ValidationError(f"ValidationSchedule.every must be a whole number >= 1, "
                                  f"got {self.every!r}")
        if not 0.0 <= float(self.start) <= 1.0:
            raise ValidationError(f"ValidationSchedule.start must be in [0, 1], got "
                                  f"{self.start!r}")

    def chunks(self, total_chunks: int) -> tuple[int, ...]:
        """The 1-based chunk counts after which a run of `total_chunks` chunks validates."""
        if total_chunks < 1:
            raise ValidationError(f"a run needs at least one chunk, got {total_chunks}")
        first = self.start * total_chunks
        return tuple(c for c in range(1, total_chunks + 1)
                     if c >= first and (total_chunks - c) % self.every == 0)


def scores_improve(new: np.ndarray, old: np.ndarray) -> np.ndarray:
    """Where score `new` replaces the kept `old`: it is finite and not lower (the later wins a
    tie), or neither is finite (nothing scored yet: keep the later)."""
    new, old = np.asarray(new, np.float64), np.asarray(old, np.float64)
    return (np.isfinite(new) & ~(new < old)) | (~np.isfinite(old) & ~np.isfinite(new))


RETRY_STREAM = 0x7E7
"""Attempt `a` of seed key `k` starts from `fold_in(k, RETRY_STREAM + a)`."""


@dataclass(frozen=True)
class Retry:
    """Train a seed again, from a fresh key, while its best validation score is below `below`
    (a non-finite score counts as below), at most `attempts` more times."""

    below: float
    attempts: int = 2

    def __post_init__(self) -> None:
        if not np.isfinite(self.below):
            raise ValidationError(f"Retry.below must be finite, got {self.below!r}")
        if isinstance(self.attempts, bool) or int(self.attempts) != self.attempts or \
                self.attempts < 1:
            raise ValidationError(f"Retry.attempts must be a whole number >= 1, got "
                                  f"{self.attempts!r}")

    def stalled(self, best: np.ndarray) -> np.ndarray:
        """Which seeds (a bool mask) the best scores `best` send to another attempt."""
        best = np.asarray(best, np.float64)
        return ~(np.isfinite(best) & (best >= self.below))


def retry_keys(keys: jax.Array, attempt: int) -> jax.Array:
    """The start keys of attempt `attempt` (1, 2, ...) of the seeds started from `keys`."""
    return jax.vmap(lambda k: jax.random.fold_in(k, RETRY_STREAM + int(attempt)))(keys)


@dataclass(frozen=True)
class Validation:
    """What `train_seeds` validates with: `make_score(trainer)` builds the score once the
    trainer exists (its compiled tree is what the score plays), the schedule, and whether a
    seed whose validation stays low trains again (`retry`)."""

    make_score: Callable[[Any], Score]
    schedule: ValidationSchedule = ValidationSchedule()
    retry: Retry | None = None


class ValidationRecord(NamedTuple):
    """The validations of a run: the update after which each was made, the scores
    (validations, seeds) and, per seed, which validation its kept parameters come from. With
    a `Retry`, `scores` and `chosen` are those of each seed's kept attempt, `attempts` how many
    runs each seed made and `kept` which of them (0: the first) it keeps."""

    updates: np.ndarray
    scores: np.ndarray
    chosen: np.ndarray
    attempts: np.ndarray | None = None
    kept: np.ndarray | None = None

    def best_scores(self) -> np.ndarray:
        """Each seed's score at its kept validation (NaN where none was made)."""
        out = np.full(self.chosen.shape, np.nan)
        made = self.chosen >= 0
        out[made] = self.scores[self.chosen[made], np.flatnonzero(made)]
        return out

    @property
    def chosen_updates(self) -> np.ndarray:
        """The update each seed's kept parameters were validated after."""
        return self.updates[self.chosen]

    def to_json(self) -> dict[str, Any]:
        out = {"updates": self.updates.tolist(), "chosen_updates": self.chosen_updates.tolist(),
               "scores": [[float(x) for x in row] for row in self.scores]}
        if self.attempts is not None:
            out["attempts"] = self.attempts.tolist()
            out["kept_attempt"] = self.kept.tolist()
        return out


class BestParams:
    """The host loop's validation (`run_training`'s `after_chunk`): at the scheduled chunks it
    scores `state.params` and keeps each seed's best; a later validation wins a tie, and a
    non-finite score never wins. With `path`, the best so far is written there atomically after
    every validation and `resume` reads it back, so a resumed run selects as an uncut one."""

    def __init__(self, score: Score, schedule: ValidationSchedule, updates_per_call: int,
                 total_updates: int, seeds: int, path: str | os.PathLike | None = None) -> None:
        if total_updates % updates_per_call:
            raise ValidationError(f"total_updates={total_updates} is not a whole number of "
                                  f"chunks of {updates_per_call}")
        self.score = score
        self.seeds = int(seeds)
        self.updates_per_call = int(updates_per_call)
        self.updates = np.asarray(schedule.chunks(total_updates // updates_per_call),
                                  np.int64) * self.updates_per_call
        self.path = None if path is None else Path(path)
        self.scores = np.full((len(self.updates), self.seeds), np.nan)
        self.made = np.zeros((len(self.updates),), bool)
        self.chosen = np.full((self.seeds,), -1, np.int64)
        self.params: Any = None

    def __call__(self, state: Any, done: int) -> None:
        hits = np.flatnonzero(self.updates == done)
        if not hits.size:
            return
        index = int(hits[0])
        scores = np.asarray(jax.device_get(self.score(state.params)), np.float64).reshape(-1)
        if scores.shape != (self.seeds,):
            raise ValidationError(f"the validation score returned shape {scores.shape}, "
                                  f"expected one score per seed ({self.seeds},)")
        self.scores[index], self.made[index] = scores, True
        params = jax.device_get(state.params)
        if self.params is None:
            self.params = params
            self.chosen[:] = index
            better = np.zeros((self.seeds,), bool)
        else:
            better = scores_improve(scores, self.best_scores())
            self.chosen = np.where(better, index, self.chosen)
            self.params = jax.tree.map(
                lambda new, old: np.where(better.reshape((-1,) + (1,) * (new.ndim - 1)),
                                          new, old), params, self.params)
        if self.path is not None:
            self._save(done)

    def best_scores(self) -> np.ndarray:
        """Each seed's score at its kept validation (NaN before the first)."""
        return ValidationRecord(self.updates, self.scores, self.chosen).best_scores()

    def record(self) -> ValidationRecord:
        """The validations made so far (`chosen` indexes them: they are the schedule's first)."""
        return ValidationRecord(self.updates[self.made], self.scores[self.made],
                                self.chosen.copy())

    def _payload(self) -> dict[str, Any]:
        return {"params": self.params, "scores": self.scores, "made": self.made,
                "chosen": self.chosen}

    def _save(self, done: int) -> None:
        save_checkpoint(self.path, self._payload(), step=done,
                        meta={"validation_updates": self.updates.tolist()})

    def resume(self, params_template: Any) -> None:
        """Read the best so far from `path` (if there is one), for a resumed run."""
        if self.path is None or not self.path.exists():
            return
        recorded = read_checkpoint_info(self.path)["meta"].get("validation_updates")
        if recorded != self.updates.tolist():
            raise ValidationError(f"{self.path}: written for validations after updates "
                                  f"{recorded}, this run validates after "
                                  f"{self.updates.tolist()}")
        template = {"params": params_template, "scores": self.scores, "made": self.made,
                    "chosen": self.chosen}
        restored = load_checkpoint(self.path, template)
        self.params = jax.device_get(restored.state["params"])
        self.scores = np.array(restored.state["scores"], np.float64)
        self.made = np.array(restored.state["made"], bool)
        self.chosen = np.array(restored.state["chosen"], np.int64)
        if (self.chosen < 0).any():
            self.params = None


__all__ = [
    "BEST_NAME", "RETRY_STREAM", "BestParams", "Retry", "Score", "Validation", "ValidationError",
    "ValidationRecord", "ValidationSchedule", "retry_keys", "scores_improve",
]

"""N independent seeds of one tree run, trained together in one jitted program.

    result = train_seeds(setup, seed_keys([0, 1, 2, 3, 4]))
    result.params["Fight"]            # every leaf has a leading seed axis of 5
    result.histories[2]["tree/mission/episode_return"]   # seed 2's curve, as train_tree names it

`SeedTrainer` wraps any trainer with the interface `train.io.run.run_training` drives (`init(key)`,
`update(state)`, `config`, `num_updates`, `guard_names(state)`) and vmaps it over a leading seed
axis of everything it carries: learner states, worlds, pools and keys. Seed `i` of a run started
from `keys` follows the run `trainer` makes from `keys[i]` alone (to float tolerance: batched
matrix products may sum in another order; one seed runs the trainer's own update, so it is that
run bit for bit). The metrics are kept per seed ("tree/seed3/Fight/loss")
so the CSV log holds every seed's columns; one checkpoint holds the whole seed axis and resumes
exactly. A seed's key is `jax.random.key(seed)`, as a one-seed run of that seed would use.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from train.io.metrics import metric_prefix
from train.io.run import run_training
from train.nodes.evaluate import EvalResult, Evaluate, make_evaluator
from train.nodes.rewards import RewardFn
from train.nodes.trainer import TreeLearningSetup, TreeTrainer, prepare_run
from train.nodes.validation import (
    BEST_NAME,
    BestParams,
    Validation,
    ValidationRecord,
    retry_keys,
    scores_improve,
)

SEED_PREFIX = "seed"
"""Per-seed metric columns are named "<prefix>/seed<i>/<metric>"."""


class SeedError(ValueError):
    """Seed keys or a seed index that cannot work."""


@dataclass(frozen=True)
class SeedsConfig:
    """What a seed run's checkpoint records: the wrapped run's config and the number of seeds
    (so that a checkpoint of 5 seeds is refused by a run of 3, naming `seeds`)."""

    run: Any
    seeds: int

    @property
    def updates_per_call(self) -> int:
        return int(self.run.updates_per_call)


def seed_keys(seeds: Sequence[int]) -> jax.Array:
    """The start keys of `seeds` (ints), stacked: `jax.random.key(s)` for each."""
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise SeedError("seed_keys: no seeds given")
    if len(set(seeds)) != len(seeds):
        raise SeedError(f"seed_keys: seeds must differ, got {seeds}")
    return jnp.stack([jax.random.key(s) for s in seeds])


def num_seeds(keys: jax.Array) -> int:
    """The length of a stacked key array's seed axis (refusing anything else)."""
    if not (hasattr(keys, "dtype") and jax.dtypes.issubdtype(keys.dtype, jax.dtypes.prng_key)):
        raise SeedError(f"seed keys must be a typed key array (jax.random.key), got "
                        f"{type(keys).__name__}")
    if keys.ndim != 1 or keys.shape[0] < 1:
        raise SeedError(f"seed keys must have shape (seeds,), got {keys.shape}")
    return int(keys.shape[0])


def split_keys(keys: jax.Array, num: int) -> jax.Array:
    """`jax.random.split(k, num)` of every seed's key: shape (seeds, num)."""
    return jax.vmap(lambda k: jax.random.split(k, num))(keys)


def take_seed(tree: Any, index: int) -> Any:
    """Seed `index` of a pytree with a leading seed axis."""
    return jax.tree.map(lambda x: x[index], tree)


def stack_seeds(trees: Sequence[Any]) -> Any:
    """The per-seed pytrees `trees` stacked along a new leading seed axis."""
    if not trees:
        raise SeedError("stack_seeds: nothing to stack")
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


class SeedTrainer:
    """`trainer` vmapped over a leading seed axis (the interface `run_training` drives); one
    seed runs `trainer.update` itself under a unit axis.

    `init(keys)` takes stacked keys (`seed_keys`); `update(state)` returns metrics with the
    per-seed ones under "seed<i>/", "env_steps" once (every seed counts the same ticks) and one
    "guard" whose code `guard_names` reads as "seed<i>/<what went non-finite>"."""

    def __init__(self, trainer: Any, seeds: int) -> None:
        if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
            raise SeedError(f"SeedTrainer: seeds must be an int >= 1, got {seeds!r}")
        self.trainer = trainer
        self.seeds = seeds
        self.config = SeedsConfig(trainer.config, seeds)
        self.num_updates = trainer.num_updates
        self.metric_prefix = metric_prefix(trainer.config)
        self._guard_names: list[str] | None = None

    def init(self, keys: jax.Array) -> Any:
        # seed by seed in a loop (lax.map): world generation compiles as for one seed, where a
        # vmapped world generator compiles far slower; init runs once, so its time is small
        return jax.lax.map(self.trainer.init, keys)

    def update(self, state: Any) -> tuple[Any, dict]:
        state, metrics = self._per_seed_update(state)
        metrics = dict(metrics)
        out: dict[str, Any] = {}
        if "env_steps" in metrics:
            out["env_steps"] = metrics.pop("env_steps")[0]
        guard = metrics.pop("guard", None)
        if guard is not None:
            out["guard"] = self._seed_guard(guard, self._per_seed_guards(state))
        for i in range(self.seeds):
            out[f"{SEED_PREFIX}{i}"] = take_seed(metrics, i)
        return state, out

    def _per_seed_update(self, state: Any) -> tuple[Any, dict]:
        if self.seeds > 1:
            return jax.vmap(self.trainer.update)(state)
        # one seed: the trainer's own program under a unit seed axis, since tracing it through
        # vmap takes over twice as long, a wait before the first update of every one-seed run
        state, metrics = self.trainer.update(take_seed(state, 0))
        return jax.tree.map(lambda x: x[None], (state, metrics))

    def _per_seed_guards(self, state: Any) -> int:
        if self._guard_names is None:
            shapes = jax.eval_shape(lambda s: take_seed(s, 0), state)
            self._guard_names = list(self.trainer.guard_names(shapes))
        return len(self._guard_names)

    def _seed_guard(self, guard: jax.Array, per_seed: int) -> jax.Array:
        """(seeds, updates) codes (-1: fine) -> (updates,): the first bad seed's code, offset by
        `seed * per_seed`."""
        bad = guard >= 0
        first = jnp.argmax(bad, axis=0)
        code = jnp.take_along_axis(guard, first[None], axis=0)[0] + first * per_seed
        return jnp.where(bad.any(axis=0), code, -1)

    def guard_names(self, state: Any) -> list[str]:
        """What each value of the combined `guard` metric names."""
        self._per_seed_guards(state)
        return [f"{SEED_PREFIX}{i}/{name}" for i in range(self.seeds)
                for name in self._guard_names]


def split_history(history: Mapping[str, np.ndarray], seeds: int, prefix: str = "tree"
                  ) -> list[dict[str, np.ndarray]]:
    """A seed run's history as one history per seed, named as a one-seed run names them
    ("tree/seed2/Fight/loss" -> seed 2's "tree/Fight/loss"; "update", "env_steps" shared)."""
    out: list[dict[str, np.ndarray]] = [{} for _ in range(seeds)]
    head = f"{prefix}/{SEED_PREFIX}"
    for name, column in history.items():
        if name.startswith(head):
            index, _, rest = name[len(head):].partition("/")
            out[int(index)][f"{prefix}/{rest}"] = column
        else:
            for h in out:
                h[name] = column
    return out


class SeedsResult(NamedTuple):
    """What `train_seeds` returns: parameters and final state with a leading seed axis, each
    seed's history (as `train_tree` names its columns) and the one-seed trainer (its `tree`,
    `act_params`, learners). With a validation, `params` are each seed's best-validated
    parameters, `final_params` those it ended with and `validation` the scores."""

    params: dict[str, Any]
    state: Any
    histories: list[dict[str, np.ndarray]]
    trainer: TreeTrainer
    validation: ValidationRecord | None = None

    @property
    def final_params(self) -> dict[str, Any]:
        """Every seed's parameters at the end of the run (`params` without a validation)."""
        return self.state.params

    @property
    def seeds(self) -> int:
        return len(self.histories)

    def seed_params(self, index: int) -> dict[str, Any]:
        """Seed `index`'s parameters by node, as a one-seed run returns them."""
        return take_seed(self.params, index)


def _processes() -> int:
    return jax.process_count()


def train_seeds(
    setup: TreeLearningSetup,
    keys: jax.Array,
    total_steps: int | None = None,
    checkpoint_dir: str | os.PathLike | None = None,
    log_dir: str | os.PathLike | None = None,
    progress: bool = True,
    resume: bool = False,
    checkpoint_every: int = 1,
    stop_after: int | None = None,
    devices: Any = None,
    validation: Validation | None = None,
) -> SeedsResult:
    """`train.nodes.trainer.train_tree` for every seed key of `keys` (shape (seeds,)) at once:
    one jitted update trains them all. The arguments are `train_tree`'s; the checkpoint under
    `checkpoint_dir` holds every seed (resume continues them all exactly), the metrics CSV
    under `log_dir` has every seed's columns ("tree/seed<i>/..."); `devices` as `train_tree`'s
    (the worlds of every seed split over them). With `validation`
    (`train.nodes.validation`), each seed's parameters are scored at the scheduled chunks and
    its best are returned as `params` (kept beside the checkpoint, so a resumed run selects as
    an uncut one). With `validation.retry`, once the run ends the seeds whose best score is
    below its bar train again together from `retry_keys` (attempt `a` under "retry<a>/" of the
    checkpoint and log folders), and each seed keeps the attempt that validated best (a later
    attempt wins a tie, as a later validation does)."""
    seeds = num_seeds(keys)
    if validation is not None and _processes() > 1:
        warnings.warn(f"train_seeds: validation during training runs in one process, this run "
                      f"has {_processes()}; every seed keeps its last parameters", stacklevel=2)
        validation = None
    args = dict(total_steps=total_steps, progress=progress, resume=resume,
                checkpoint_every=checkpoint_every, stop_after=stop_after, devices=devices,
                validation=validation)
    result = _train_once(setup, keys, checkpoint_dir, log_dir, **args)
    retry = None if validation is None else validation.retry
    if retry is None or stop_after is not None or result.validation is None:
        return result
    attempts, kept = np.ones((seeds,), np.int64), np.zeros((seeds,), np.int64)
    for attempt in range(1, int(retry.attempts) + 1):
        record = result.validation
        again = np.flatnonzero(retry.stalled(record.best_scores()))
        if not again.size:
            break
        if progress:
            print(f"train_seeds: seeds {again.tolist()} validated below {retry.below:g}; "
                  f"training them again (attempt {attempt + 1} of {retry.attempts + 1})")
        sub = _train_once(setup, retry_keys(keys[again], attempt),
                          _attempt_dir(checkpoint_dir, attempt), _attempt_dir(log_dir, attempt),
                          **args)
        better = scores_improve(sub.validation.best_scores(), record.best_scores()[again])
        attempts[again] += 1
        kept[again[better]] = attempt
        result = _merge_seeds(result, sub, again[better], np.flatnonzero(better))
    record = result.validation._replace(attempts=attempts, kept=kept)
    return result._replace(validation=record)


def _attempt_dir(folder: str | os.PathLike | None, attempt: int) -> Path | None:
    return None if folder is None else Path(folder) / f"retry{attempt}"


def _merge_seeds(result: SeedsResult, sub: SeedsResult, into: np.ndarray,
                 take: np.ndarray) -> SeedsResult:
    """`result` with its seeds `into` replaced by the seeds `take` of `sub`."""
    if not into.size:
        return result

    def put(a: Any, b: Any) -> Any:
        return jnp.asarray(a).at[into].set(jnp.asarray(b)[take])

    histories = list(result.histories)
    for i, j in zip(into, take, strict=True):
        histories[int(i)] = sub.histories[int(j)]
    record, part = result.validation, sub.validation
    scores, chosen = record.scores.copy(), record.chosen.copy()
    scores[:, into] = part.scores[:, take]
    chosen[into] = part.chosen[take]
    return result._replace(params=jax.tree.map(put, result.params, sub.params),
                           state=jax.tree.map(put, result.state, sub.state),
                           histories=histories,
                           validation=record._replace(scores=scores, chosen=chosen))


def _train_once(setup: TreeLearningSetup, keys: jax.Array,
                checkpoint_dir: str | os.PathLike | None, log_dir: str | os.PathLike | None,
                total_steps: int | None, progress: bool, resume: bool, checkpoint_every: int,
                stop_after: int | None, devices: Any, validation: Validation | None
                ) -> SeedsResult:
    """One run of `train_seeds`'s seeds together, without retries."""
    seeds = num_seeds(keys)
    trainer, updates = prepare_run(setup, total_steps, stop_after, "train_seeds")
    wrapped = SeedTrainer(trainer, seeds)
    best = None
    if validation is not None:
        path = None if checkpoint_dir is None else Path(checkpoint_dir) / BEST_NAME
        best = BestParams(validation.make_score(trainer), validation.schedule,
                          trainer.config.updates_per_call, trainer.num_updates, seeds, path)
        if resume:
            best.resume(jax.eval_shape(wrapped.init, keys).params)
    state, history = run_training(wrapped, keys, updates, checkpoint_dir, log_dir, progress,
                                  resume, checkpoint_every, mesh=devices, after_chunk=best)
    histories = split_history(history, seeds, wrapped.metric_prefix)
    if best is None or best.params is None:
        return SeedsResult(state.params, state, histories, trainer,
                           None if best is None else best.record())
    params = jax.tree.map(jax.numpy.asarray, best.params)
    return SeedsResult(params, state, histories, trainer, best.record())


def evaluate_seeds(tree: Any, tick_params: Any, env: Any, reward_fn: RewardFn,
                   n_episodes: int, key: jax.Array, max_steps: int | None = None,
                   reset: Any = None, evaluate: Evaluate | None = None) -> list[EvalResult]:
    """`train.nodes.evaluate.evaluate_tree` of every seed's tick parameters (`tick_params`
    with a leading seed axis) on the same `n_episodes` missions (one `key` for all seeds).
    One evaluator, compiled once, runs seed after seed, so each seed's result is exactly what
    evaluating it alone gives; `evaluate`, when given, is that evaluator already built for
    these arguments (`train.nodes.evaluate.shared_evaluators`). One `EvalResult` per seed."""
    leaves = jax.tree.leaves(tick_params)
    if not leaves:
        raise SeedError("evaluate_seeds: tick_params has no arrays to read the seed axis from")
    seeds = int(leaves[0].shape[0])
    if evaluate is None:
        evaluate = make_evaluator(tree, env, reward_fn, n_episodes, max_steps, reset)
    out = []
    for i in range(seeds):
        reward, health, steps, terminated = jax.device_get(
            evaluate(take_seed(tick_params, i), key))
        out.append(EvalResult(np.asarray(reward, np.float64), np.asarray(health, np.float64),
                              np.asarray(steps, np.int64), np.asarray(terminated, bool)))
    return out


def pool_evaluations(results: Sequence[EvalResult]) -> EvalResult:
    """Per-seed evaluations as one, seed-major (seed 0's missions first); `unpool` undoes it."""
    if not results:
        raise SeedError("pool_evaluations: no evaluations")
    sizes = {len(r.reward) for r in results}
    if len(sizes) != 1:
        raise SeedError(f"pool_evaluations: seeds have different mission counts {sorted(sizes)}")
    return EvalResult(*(np.concatenate([np.asarray(getattr(r, f)) for r in results])
                        for f in EvalResult._fields))


def unpool(evaluation: EvalResult, seeds: int) -> list[EvalResult]:
    """A pooled evaluation (`pool_evaluations`) split back into its `seeds` equal parts."""
    n = len(evaluation.reward)
    if seeds < 1 or n % seeds:
        raise SeedError(f"unpool: {n} missions do not split into {seeds} equal seeds")
    parts = [np.split(np.asarray(getattr(evaluation, f)), seeds) for f in EvalResult._fields]
    return [EvalResult(*(p[i] for p in parts)) for i in range(seeds)]


def seed_path(path: str | os.PathLike, index: int) -> Path:
    """Where seed `index`'s copy of a file goes: `path` itself for seed 0, else
    `<stem>.seed<index><suffix>` beside it (so a one-seed run's files keep their names)."""
    path = Path(path)
    if index == 0:
        return path
    return path.with_name(f"{path.stem}.{SEED_PREFIX}{index}{path.suffix}")


__all__ = [
    "SEED_PREFIX", "SeedError", "SeedTrainer", "SeedsConfig", "SeedsResult", "evaluate_seeds",
    "num_seeds", "pool_evaluations", "seed_keys", "seed_path", "split_history", "split_keys",
    "stack_seeds", "take_seed", "train_seeds", "unpool",
]

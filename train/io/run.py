"""The host loop around a trainer: jitted chunks of updates, metrics out, checkpoints, NaN guard.

`run_training` calls the trainer's jitted `update` (one chunk of `config.updates_per_call`
updates) until `total_updates` are done. After every chunk it checks the metrics and parameters
for NaN/inf (raising `NonFiniteError` before anything is saved, so the last good checkpoint stays),
streams the per-update metrics to tqdm, CSV and TensorBoard, and checkpoints every
`checkpoint_every` chunks. `resume=True` continues from the checkpoint exactly where it stopped.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from train.io.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from train.io.distributed import (
    MeshTrainer,
    agree_on_step,
    current_mesh,
    is_main_process,
    needs_mesh,
    world_mesh,
)
from train.io.metrics import (
    CsvSink,
    NonFiniteError,
    ProgressSink,
    TensorBoardSink,
    chunk_columns,
    describe_value,
    find_non_finite,
    metric_prefix,
    rows_of,
    state_non_finite,
)

__all__ = ["CHECKPOINT_NAME", "NonFiniteError", "checkpoint_path", "run_training"]

CHECKPOINT_NAME = "checkpoint.jbt"
METRICS_CSV = "metrics.csv"


def checkpoint_path(checkpoint_dir: str | os.PathLike) -> Path:
    """Where `run_training` keeps the latest good checkpoint inside `checkpoint_dir`."""
    return Path(checkpoint_dir) / CHECKPOINT_NAME


def _key_record(key: jax.Array) -> list:
    """The start key as plain data, recorded so that resuming with another seed is refused."""
    if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key):
        return np.asarray(jax.random.key_data(key)).tolist()
    return np.asarray(key).tolist()


def run_training(
    trainer: Any,
    key: jax.Array,
    total_updates: int | None = None,
    checkpoint_dir: str | os.PathLike | None = None,
    log_dir: str | os.PathLike | None = None,
    progress: bool = True,
    resume: bool = False,
    checkpoint_every: int = 1,
    mesh: Any = None,
    after_chunk: Callable[[Any, int], None] | None = None,
) -> tuple[Any, dict[str, np.ndarray]]:
    """Train `trainer` for `total_updates` updates (default: its whole run) from `key`.

    Returns the final state and the history of this call's updates: one float64 column per
    metric ("ppo/value_loss", ...; the prefix is the trainer's `metric_prefix` where it has one,
    else named after its config), with "update" (1-based, counted from the start of the run)
    and "env_steps" where the trainer reports it. With `log_dir`, metrics go to
    `log_dir/metrics.csv` and TensorBoard event files in `log_dir`. With `checkpoint_dir`, the
    state is saved atomically to `checkpoint_dir/checkpoint.jbt`; `resume=True` loads it (if
    present) and continues, and refuses a checkpoint of another config or start key.

    With `mesh` (`train.io.distributed.world_mesh`, a device count, or the mesh of an enclosing
    `training_mesh` block; always in a multi-process run) the worlds are split over its
    devices, only process 0 writes logs and checkpoints, every process resumes from the
    checkpoint, and the returned state is gathered onto every host.

    `after_chunk(state, updates_done)` is called after every good chunk, before its checkpoint
    (e.g. `train.nodes.validation.BestParams`, which scores the parameters on held-out missions).
    """
    config = trainer.config
    chunk = int(config.updates_per_call)
    total = int(trainer.num_updates if total_updates is None else total_updates)
    if total < 1 or total % chunk:
        raise ValueError(
            f"run_training: total_updates={total} must be a positive multiple of the "
            f"trainer's updates_per_call={chunk}"
        )
    if checkpoint_every < 1:
        raise ValueError(f"run_training: checkpoint_every must be >= 1, got {checkpoint_every}")
    if resume and checkpoint_dir is None:
        raise ValueError("run_training: resume=True needs a checkpoint_dir")
    prefix = getattr(trainer, "metric_prefix", None) or metric_prefix(config)
    start_key = _key_record(key)
    ckpt = None if checkpoint_dir is None else checkpoint_path(checkpoint_dir)
    if mesh is None:
        mesh = current_mesh()
    if mesh is None and needs_mesh():
        mesh = world_mesh()
    if isinstance(trainer, MeshTrainer):
        runner = trainer
    else:
        runner = None if mesh is None else MeshTrainer(trainer, world_mesh(mesh), key)
    main = is_main_process()

    if resume and ckpt.exists():
        restored = load_checkpoint(ckpt, jax.eval_shape(trainer.init, key), config=config)
        if restored.meta.get("start_key") != start_key:
            raise CheckpointError(
                f"checkpoint {ckpt}: the run was started from key "
                f"{restored.meta.get('start_key')}, resume was called with key {start_key}"
            )
        state, done = restored.state, restored.step
        if done > total:
            raise ValueError(
                f"run_training: checkpoint {ckpt} is at update {done}, past total_updates={total}"
            )
        resumed = True
    else:
        init = jax.jit(trainer.init) if runner is None else runner.init
        state, done, resumed = init(key), 0, False
    if runner is not None:
        agree_on_step(done)  # before any program runs on the mesh from the restored state
        if resumed:
            state = runner.place(state)
    last_saved = done if resumed else None
    update = jax.jit(trainer.update) if runner is None else runner.update

    sinks: list[Any] = [ProgressSink(total, initial=done, disable=not (progress and main),
                                     desc=prefix)]
    if log_dir is not None and main:
        log_dir = Path(log_dir)
        sinks.append(CsvSink(log_dir / METRICS_CSV, resume_after=done if resumed else None))
        purge = (
            int(np.max(state.env_steps)) if resumed and hasattr(state, "env_steps") else None
        )
        step_column = "env_steps" if hasattr(state, "env_steps") else "update"
        sinks.append(TensorBoardSink(log_dir, step_column=step_column, purge_step=purge))
    history: list[dict[str, np.ndarray]] = []
    chunks_run = 0
    try:
        while done < total:
            new_state, metrics = update(state)
            columns = chunk_columns(metrics, prefix)
            if f"{prefix}/env_steps" in columns:
                columns = {"env_steps": columns.pop(f"{prefix}/env_steps"), **columns}
            guard = columns.pop(f"{prefix}/guard", None)
            bad = find_non_finite(columns, skip=("env_steps",))
            if guard is not None and (guard >= 0).any() and (
                    bad is None or int(np.argmax(guard >= 0)) <= bad[0]):
                index = int(np.argmax(guard >= 0))
                name = trainer.guard_names(state)[int(guard[index])]
                _raise_non_finite(f"{prefix}/{name}", "nan/inf", done + index + 1, columns,
                                  index, ckpt, last_saved, sinks, done)
            if bad is None:
                # the whole state (parameters, optimiser, replay buffers, worlds), so that a
                # checkpoint written from it is a good one
                leaves = state_non_finite(new_state)
                if leaves:
                    _raise_non_finite(f"{prefix}/{leaves[0]}", "nan/inf", done + chunk,
                                      columns, chunk - 1, ckpt, last_saved, sinks, done)
            else:
                index, names = bad
                value = describe_value(float(columns[names[0]][index]))
                _raise_non_finite(names[0], value, done + index + 1, columns, index, ckpt,
                                  last_saved, sinks, done, also=names[1:])
            rows = rows_of(columns, done + 1)
            for sink in sinks:
                sink.write(rows)
            history.append(
                {"update": np.arange(done + 1, done + chunk + 1, dtype=np.float64), **columns}
            )
            state, done, chunks_run = new_state, done + chunk, chunks_run + 1
            if after_chunk is not None:
                after_chunk(state, done)
            if ckpt is not None and (chunks_run % checkpoint_every == 0 or done == total):
                host = state if runner is None else runner.gather(state)  # all processes
                if main:
                    save_checkpoint(
                        ckpt,
                        host,
                        step=done,
                        config=config,
                        meta={"start_key": start_key, "algorithm": prefix},
                    )
                last_saved = done
    finally:
        for sink in sinks:
            sink.close()
    if runner is not None:
        state = runner.gather(state)
    return state, _concatenate(history)


def _raise_non_finite(
    name: str,
    value: str,
    update_number: int,
    columns: dict[str, np.ndarray],
    index: int,
    ckpt: Path | None,
    last_saved: int | None,
    sinks: list[Any],
    done: int,
    also: list[str] = (),
) -> None:
    """Log the chunk's good updates before `index`, then raise naming the quantity and update."""
    good = {k: v[:index] for k, v in columns.items()}
    for sink in sinks:
        sink.write(rows_of(good, done + 1))
    where = f"update {update_number}"
    if "env_steps" in columns:
        where += f" (env step {int(columns['env_steps'][index])})"
    others = f"; also non-finite there: {', '.join(also)}" if also else ""
    if ckpt is None:
        kept = "no checkpoint_dir was given"
    elif last_saved is None:
        kept = f"no checkpoint had been written to {ckpt} yet"
    else:
        kept = f"the last good checkpoint {ckpt} (update {last_saved}) is left untouched"
    raise NonFiniteError(f"{name} became {value} at {where}{others}; training stopped, {kept}")


def _concatenate(history: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    if not history:
        return {}
    names = list(history[0])
    return {n: np.concatenate([h[n] for h in history if n in h]) for n in names}

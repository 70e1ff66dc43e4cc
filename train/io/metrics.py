"""Per-update metrics out of a jitted chunk: flattening, the finiteness guard, and the sinks.

A trainer's `update(state)` returns a dict of arrays whose leading axis is the chunk's updates.
Here they become host-side columns of floats (one per update), are checked for NaN/inf, and are
written to a CSV file, TensorBoard event files (tensorboardX) and a tqdm progress bar.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from train.io.checkpoint import write_atomic

# Metrics that describe finished episodes; an update in which none finished carries no value.
EPISODE_METRICS = ("episode_return", "episode_length")


class NonFiniteError(FloatingPointError):
    """A loss, metric or parameter became NaN or infinite; the message names it and the update."""


def metric_prefix(config: Any) -> str:
    """The name space of a trainer's metrics: `PPOConfig` -> "ppo"."""
    name = type(config).__name__
    return (name[: -len("Config")] if name.endswith("Config") else name).lower()


def chunk_columns(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, np.ndarray]:
    """Host copies of a chunk's metrics as float64 columns (updates,), trailing axes averaged.

    Nested dicts become "a/b" names; `prefix` is put in front ("ppo/value_loss"). Episode
    statistics of updates in which no episode ended (count in "episodes" is 0) become NaN, so
    that averages and plots skip them instead of reading a 0 return.
    """
    host = jax.device_get(dict(metrics))
    columns: dict[str, np.ndarray] = {}
    for name, value in _flatten(host):
        array = np.asarray(value, dtype=np.float64)
        if array.ndim == 0:
            raise ValueError(f"metric {name!r} has no leading update axis (a scalar)")
        columns[name] = array.reshape(array.shape[0], -1).mean(axis=1)
    if "episodes" in columns:
        none_ended = columns["episodes"] == 0
        for name in EPISODE_METRICS:
            if name in columns:
                columns[name] = np.where(none_ended, np.nan, columns[name])
    return {(f"{prefix}/{k}" if prefix else k): v for k, v in columns.items()}


def _flatten(tree: Mapping[str, Any], parent: str = "") -> Iterable[tuple[str, Any]]:
    for key, value in tree.items():
        name = f"{parent}/{key}" if parent else str(key)
        if isinstance(value, Mapping):
            yield from _flatten(value, name)
        else:
            yield name, value


def _guard_order(name: str) -> tuple[int, str]:
    """Losses are named first when several quantities go bad in the same update."""
    return (0 if "loss" in name.rsplit("/", 1)[-1] else 1, name)


def find_non_finite(
    columns: Mapping[str, np.ndarray], skip: Iterable[str] = ()
) -> tuple[int, list[str]] | None:
    """The first row index holding a NaN/inf, and the names bad there (losses first); None if clean.

    Episode statistics are NaN by design where no episode ended, so their NaNs are not counted
    (an infinite one still is); names in `skip` are not checked at all.
    """
    skip = set(skip)
    first: int | None = None
    for name, column in columns.items():
        if name in skip:
            continue
        bad = (
            np.isinf(column) if name.rsplit("/", 1)[-1] in EPISODE_METRICS else ~np.isfinite(column)
        )
        if bad.any():
            index = int(np.argmax(bad))
            first = index if first is None else min(first, index)
    if first is None:
        return None
    names = []
    for name, column in columns.items():
        if name in skip:
            continue
        value = column[first]
        episode = name.rsplit("/", 1)[-1] in EPISODE_METRICS
        if np.isinf(value) if episode else not np.isfinite(value):
            names.append(name)
    return first, sorted(names, key=_guard_order)


def describe_value(value: float) -> str:
    return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")


@functools.partial(jax.jit, static_argnums=1)
def _leaf_finite(tree: Any, inf_ok: bool = False) -> Any:
    def ok(x):
        if not jnp.issubdtype(x.dtype, jnp.inexact):
            return True
        return ~jnp.any(jnp.isnan(x)) if inf_ok else jnp.all(jnp.isfinite(x))

    return jax.tree.map(ok, tree)


def non_finite_leaves(tree: Any, inf_ok: bool = False) -> list[str]:
    """Paths ("params/Dense_0/kernel") of the floating leaves of `tree` holding a NaN or inf
    (only a NaN with `inf_ok`: worlds use inf as a sentinel, e.g. a ray that hit nothing)."""
    flags = jax.device_get(_leaf_finite(tree, inf_ok))
    bad = []
    for path, ok in jax.tree_util.tree_flatten_with_path(flags)[0]:
        if not bool(ok):
            bad.append(
                "/".join(
                    str(getattr(p, "key", getattr(p, "idx", getattr(p, "name", p)))) for p in path
                )
            )
    return bad


def state_non_finite(state: Any) -> list[str]:
    """Non-finite leaves of a training state: the learners' parts (`nodes` of a tree run,
    `learner` of a flat one) must be finite; the rest (worlds, environments, pools) NaN-free."""
    for part in ("nodes", "learner"):
        if hasattr(state, part):
            strict = non_finite_leaves({part: getattr(state, part)})
            rest = {f.name: getattr(state, f.name) for f in dataclasses.fields(state)
                    if f.name != part}
            return strict + non_finite_leaves(rest, inf_ok=True)
    return non_finite_leaves(state)


# ---------------------------------------------------------------- sinks


class CsvSink:
    """One row per update in a CSV file, the column set fixed by the first row written.

    `resume_after=n` keeps the rows of updates 1..n already in the file and drops later ones
    (written by a run that stopped before its next checkpoint), so a resumed run leaves no
    duplicates.
    """

    def __init__(self, path: str | os.PathLike, resume_after: int | None = None):
        self.path = Path(path)
        self.fieldnames: list[str] | None = None
        if resume_after is not None and self.path.exists():
            with self.path.open(newline="") as handle:
                reader = csv.DictReader(handle)
                self.fieldnames = list(reader.fieldnames or []) or None
                kept = [row for row in reader if int(float(row["update"])) <= resume_after]
            if self.fieldnames:
                buffer = io.StringIO()
                writer = csv.DictWriter(buffer, self.fieldnames, lineterminator="\n")
                writer.writeheader()
                writer.writerows(kept)
                write_atomic(self.path, buffer.getvalue().encode())
        elif self.path.exists():
            self.path.unlink()
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def write(self, rows: list[dict[str, float]]) -> None:
        if not rows:
            return
        new_file = self.fieldnames is None
        if new_file:
            self.fieldnames = list(rows[0])
        with self.path.open("a", newline="") as handle:
            writer = csv.DictWriter(
                handle, self.fieldnames, restval="", extrasaction="ignore", lineterminator="\n"
            )
            if new_file:
                writer.writeheader()
            writer.writerows({k: _csv_value(v) for k, v in row.items()} for row in rows)

    def close(self) -> None:
        pass


def _csv_value(value: float) -> str:
    if isinstance(value, float) and math.isnan(value):
        return ""
    if isinstance(value, float) and value.is_integer() and abs(value) < 2**53:
        return str(int(value))
    return repr(value)


def read_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Columns of a metrics CSV as float arrays (blank cells are NaN)."""
    with Path(path).open(newline="") as handle:
        reader = csv.DictReader(handle)
        names = list(reader.fieldnames or [])
        rows = list(reader)
    return {
        n: np.array([float(r[n]) if r[n] not in ("", None) else np.nan for r in rows])
        for n in names
    }


class TensorBoardSink:
    """Scalars to TensorBoard event files; the x axis is `step_column` (env steps when present).

    On resume, `purge_step` discards events a crashed run wrote past its last checkpoint.
    """

    def __init__(
        self, log_dir: str | os.PathLike, step_column: str = "update", purge_step: int | None = None
    ):
        from tensorboardX import SummaryWriter

        self.step_column = step_column
        self.writer = SummaryWriter(str(log_dir), purge_step=purge_step)

    def write(self, rows: list[dict[str, float]]) -> None:
        for row in rows:
            step = int(row.get(self.step_column, row["update"]))
            for name, value in row.items():
                if name != self.step_column and not math.isnan(value):
                    self.writer.add_scalar(name, value, global_step=step)
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()


def _tqdm_class(disable: bool) -> type:
    """tqdm's notebook bar where ipywidgets can draw it, else the text bar (tqdm.auto without
    ipywidgets falls back to text too, but warns in every notebook cell that trains)."""
    import importlib.util

    if not disable and importlib.util.find_spec("ipywidgets") is not None:
        from tqdm.auto import tqdm
    else:
        from tqdm.std import tqdm
    return tqdm


COMPILING = "compiling the first chunk"
"""The bar's postfix until the first chunk lands: its program compiles first, which on an empty
compilation cache is most of the wait for a first result."""


class ProgressSink:
    """A tqdm bar over updates whose postfix shows the last mean episode return and the losses
    (`COMPILING` until the first chunk is written)."""

    def __init__(
        self, total: int, initial: int = 0, disable: bool = False, desc: str | None = None
    ):
        self.bar = _tqdm_class(disable)(
            total=total,
            initial=initial,
            unit="update",
            disable=disable,
            desc=desc,
            dynamic_ncols=True,
        )
        self.last_return = math.nan
        self.bar.set_postfix_str(COMPILING)

    def write(self, rows: list[dict[str, float]]) -> None:
        if not rows:
            return
        postfix: dict[str, str] = {}
        for row in rows:
            for name, value in row.items():
                if name.endswith("episode_return") and not math.isnan(value):
                    self.last_return = value
        postfix["return"] = f"{self.last_return:.1f}"
        for name, value in rows[-1].items():
            short = name.rsplit("/", 1)[-1]
            if "loss" in short:
                postfix[short] = f"{value:.3g}"
        self.bar.set_postfix(postfix, refresh=False)
        self.bar.update(len(rows))

    def close(self) -> None:
        self.bar.close()


def rows_of(columns: Mapping[str, np.ndarray], first_update: int) -> list[dict[str, float]]:
    """Per-update rows {"update": n, name: value, ...}, updates numbered from `first_update`."""
    length = len(next(iter(columns.values()))) if columns else 0
    return [
        {"update": float(first_update + i), **{k: float(v[i]) for k, v in columns.items()}}
        for i in range(length)
    ]

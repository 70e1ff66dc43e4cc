"""Learning-curve plots: mean episode return against environment steps, smoothed, seeds as a band.

Figures are built with `matplotlib.figure.Figure` on the Agg canvas, without pyplot, so plotting
never touches matplotlib's global backend or figure manager (safe in tests and headless runs).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over `window` points, skipping NaNs (NaN only where all are NaN).

    Point i averages the finite values among `values[max(0, i - window + 1) : i + 1]`, so the
    curve starts at the first value and never looks into the future.
    """
    values = np.asarray(values, dtype=np.float64)
    if window < 1:
        raise ValueError(f"smooth: window must be >= 1, got {window}")
    finite = np.isfinite(values)
    sums = np.concatenate([[0.0], np.cumsum(np.where(finite, values, 0.0))])
    counts = np.concatenate([[0], np.cumsum(finite)])
    hi = np.arange(1, len(values) + 1)
    lo = np.maximum(hi - window, 0)
    n = counts[hi] - counts[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (sums[hi] - sums[lo]) / np.maximum(n, 1), np.nan)


def new_figure(width: float = 6.0, height: float = 4.0) -> tuple[Figure, Axes]:
    """A figure with one axes, attached to an Agg canvas (no pyplot state)."""
    figure = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(figure)
    return figure, figure.add_subplot()


def plot_learning_curve(
    steps: np.ndarray,
    returns: np.ndarray,
    *,
    ax: Axes | None = None,
    label: str | None = None,
    window: int = 10,
    band: str = "minmax",
    color: str | None = None,
    raw_alpha: float = 0.25,
) -> Axes:
    """Plot return against env steps; `returns` is (T,) for one seed or (seeds, T) for several.

    One seed: the raw curve, faint, under its smoothed line. Several: the mean of the smoothed
    curves with a band over seeds, `band="minmax"` (lowest to highest) or `"std"` (mean ± one
    standard deviation). NaNs (updates in which no episode ended) are skipped by the smoothing.
    """
    steps = np.asarray(steps, dtype=np.float64)
    returns = np.asarray(returns, dtype=np.float64)
    if returns.ndim not in (1, 2) or returns.shape[-1] != steps.shape[0]:
        raise ValueError(
            f"plot_learning_curve: returns of shape {returns.shape} do not match steps of shape "
            f"{steps.shape} (want (T,) or (seeds, T) with T = len(steps))"
        )
    if band not in ("minmax", "std"):
        raise ValueError(f"plot_learning_curve: band must be 'minmax' or 'std', got {band!r}")
    if ax is None:
        ax = new_figure()[1]
    if returns.ndim == 1:
        (raw,) = ax.plot(steps, returns, alpha=raw_alpha, color=color, linewidth=1)
        ax.plot(steps, smooth(returns, window), color=raw.get_color(), label=label, linewidth=2)
    else:
        curves = np.stack([smooth(r, window) for r in returns])
        with warnings.catch_warnings():  # all-NaN columns (no episode ended yet) stay NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(curves, axis=0)
            if band == "minmax":
                low, high = np.nanmin(curves, axis=0), np.nanmax(curves, axis=0)
            else:
                spread = np.nanstd(curves, axis=0)
                low, high = mean - spread, mean + spread
        (line,) = ax.plot(steps, mean, color=color, label=label, linewidth=2)
        ax.fill_between(steps, low, high, color=line.get_color(), alpha=raw_alpha, linewidth=0)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean episode return")
    ax.grid(True, alpha=0.3)
    if label is not None:
        ax.legend(loc="best")
    return ax


def return_column(history: Mapping[str, np.ndarray]) -> str:
    """The name of the episode-return column of a history or metrics CSV ("ppo/episode_return")."""
    names = [n for n in history if n.rsplit("/", 1)[-1] == "episode_return"]
    if len(names) != 1:
        raise KeyError(f"expected one episode_return column, found {names} in {sorted(history)}")
    return names[0]


def plot_histories(
    runs: Mapping[str, Sequence[Mapping[str, np.ndarray]]],
    *,
    window: int = 10,
    band: str = "minmax",
    title: str | None = None,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Learning curves of several labelled runs, each a list of seed histories on one axes.

    A history is what `run_training` returns or `metrics.read_csv` reads: it needs an
    "env_steps" column and one "*/episode_return" column; seeds of a run must share env steps.
    With `path`, the figure is also saved there (PNG, SVG or PDF by the suffix).
    """
    figure, ax = new_figure()
    for label, seeds in runs.items():
        if not seeds:
            raise ValueError(f"plot_histories: run {label!r} has no histories")
        steps = np.asarray(seeds[0]["env_steps"])
        for i, history in enumerate(seeds[1:], start=1):
            if not np.array_equal(np.asarray(history["env_steps"]), steps):
                raise ValueError(f"plot_histories: run {label!r} seed {i} has other env steps")
        returns = np.stack([np.asarray(h[return_column(h)]) for h in seeds])
        plot_learning_curve(
            steps,
            returns[0] if len(seeds) == 1 else returns,
            ax=ax,
            label=label,
            window=window,
            band=band,
        )
    if title:
        ax.set_title(title)
    if path is not None:
        save_figure(figure, path)
    return figure


def save_figure(figure: Figure, path: str | os.PathLike, dpi: int = 100) -> Path:
    """Write `figure` to `path`, creating the directory."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=dpi)
    return path

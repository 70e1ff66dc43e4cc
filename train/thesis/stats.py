"""Confidence intervals of a table row over seeds and missions.

A row trained on S seeds and evaluated on M missions per seed gives an (S, M) array of one
metric. Its estimate is the mean over seeds of the per-seed mission means. The interval is a
two-stage (hierarchical) percentile bootstrap: each resample draws S seeds with replacement, then
for each drawn seed M of its missions with replacement, and takes the mean of those per-seed
means; the interval is the `(1 - level) / 2` and `(1 + level) / 2` quantiles of the resampled
means ("inverted CDF": the smallest resampled value whose share at or below it reaches the
quantile). With one seed it is the bootstrap over missions only, which ignores seed-to-seed
variation: the seed count goes with every interval.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

LEVEL = 0.95
RESAMPLES = 2000
METHOD = "hierarchical percentile bootstrap (seeds, then missions within each seed)"


class StatsError(ValueError):
    """Values or settings an interval cannot be computed from."""


@dataclass(frozen=True)
class Interval:
    """An estimate with its bootstrap interval, over `seeds` seeds of `missions` missions."""

    mean: float
    low: float
    high: float
    seeds: int
    missions: int

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def rounded(self, digits: int = 3) -> dict[str, Any]:
        """`as_dict` with the floats rounded (what a table.json row stores)."""
        return {k: (round(x, digits) if isinstance(x, float) else x)
                for k, x in self.as_dict().items()}

    def text(self, digits: int = 1) -> str:
        return f"{self.mean:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def _grid(values: Any) -> np.ndarray:
    v = np.asarray(values, np.float64)
    if v.ndim != 2 or v.shape[0] < 1 or v.shape[1] < 1:
        raise StatsError(f"values must be (seeds, missions) with both >= 1, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise StatsError("values hold NaN or inf")
    return v


def _where(where: Any, shape: tuple[int, ...]) -> np.ndarray | None:
    if where is None:
        return None
    w = np.asarray(where, bool)
    if w.shape != shape:
        raise StatsError(f"where must have the values' shape {shape}, got {w.shape}")
    return w


def seed_means(values: Any, where: Any = None) -> np.ndarray:
    """Each seed's mean over its missions (where `where`, NaN for a seed with none):
    (S, M) -> (S,)."""
    v = _grid(values)
    w = _where(where, v.shape)
    if w is None:
        return v.mean(axis=1)
    count = w.sum(axis=1)
    return np.where(count > 0, (v * w).sum(axis=1) / np.maximum(count, 1), np.nan)


def resampled_means(values: Any, seed_index: np.ndarray, mission_index: np.ndarray,
                    where: Any = None) -> np.ndarray:
    """The statistic of given resamples: resample b takes seeds `seed_index[b]` (B, S) and,
    for its j-th drawn seed, missions `mission_index[b, j]` (B, S, M); returns (B,) means of
    the drawn seeds' means of their drawn missions. With `where` (S, M) only those missions
    count: a drawn seed with none of them drawn drops out of its resample, and a resample
    left with no seed is NaN."""
    v = _grid(values)
    w = _where(where, v.shape)
    seed_index, mission_index = np.asarray(seed_index), np.asarray(mission_index)
    if seed_index.ndim != 2 or mission_index.shape != (*seed_index.shape, v.shape[1]):
        raise StatsError(f"seed_index (B, S) and mission_index (B, S, M) do not fit values "
                         f"{v.shape}: got {seed_index.shape} and {mission_index.shape}")
    drawn = v[seed_index[..., None], mission_index]  # (B, S, M)
    if w is None:
        return drawn.mean(axis=2).mean(axis=1)
    keep = w[seed_index[..., None], mission_index]
    count = keep.sum(axis=2)
    per_seed = (drawn * keep).sum(axis=2) / np.maximum(count, 1)
    seeds = (count > 0).sum(axis=1)
    total = np.where(count > 0, per_seed, 0.0).sum(axis=1)
    return np.where(seeds > 0, total / np.maximum(seeds, 1), np.nan)


def percentile_interval(samples: Any, level: float = LEVEL) -> tuple[float, float]:
    """The (1 - level) / 2 and (1 + level) / 2 inverted-CDF quantiles of `samples`."""
    if not 0.0 < level < 1.0:
        raise StatsError(f"level must be in (0, 1), got {level}")
    s = np.asarray(samples, np.float64).ravel()
    if s.size == 0:
        raise StatsError("no bootstrap samples")
    s = np.sort(s)
    n = s.size
    # the k-th smallest (1-based) with k = ceil(q * n), q * n rounded first so that 0.025 * 40
    # counts as the whole number 1 it is meant to be
    ranks = [max(int(np.ceil(round(q * n, 9))), 1) for q in ((1 - level) / 2, (1 + level) / 2)]
    return float(s[ranks[0] - 1]), float(s[min(ranks[1], n) - 1])


def bootstrap_interval(values: Any, resamples: int = RESAMPLES, level: float = LEVEL,
                       seed: int = 0, where: Any = None) -> Interval:
    """The mean over seeds of per-seed mission means of `values` (S, M), with its
    hierarchical bootstrap interval from `resamples` resamples drawn from numpy's generator
    seeded with `seed` (so a table is reproducible). `where` (S, M) restricts both to those
    missions (e.g. the steps of finished missions): seeds without any drop out."""
    v = _grid(values)
    w = _where(where, v.shape)
    if w is not None and not w.any():
        raise StatsError("where selects no mission")
    if int(resamples) < 1:
        raise StatsError(f"resamples must be >= 1, got {resamples}")
    s, m = v.shape
    rng = np.random.default_rng(seed)
    seed_index = rng.integers(0, s, size=(int(resamples), s))
    mission_index = rng.integers(0, m, size=(int(resamples), s, m))
    means = resampled_means(v, seed_index, mission_index, w)
    low, high = percentile_interval(means[np.isfinite(means)], level)
    return Interval(float(np.nanmean(seed_means(v, w))), low, high, s, m)


def row_statistics(metrics: dict[str, Any], won: Any, seeds: int) -> dict[str, Any]:
    """What a table row gets from its pooled, seed-major missions: for each metric in
    `metrics` (name -> (S*M,) values) the per-seed means and the interval, and missions won
    (`won`, (S*M,) booleans) in all and per seed."""
    out: dict[str, Any] = {"seeds": int(seeds), "interval_method": METHOD, "level": LEVEL,
                           "per_seed": {}, "interval": {}}
    for name, values in metrics.items():
        flat = np.asarray(values, np.float64)
        if flat.size % seeds:
            raise StatsError(f"{name}: {flat.size} missions do not split into {seeds} seeds")
        grid = flat.reshape(seeds, -1)
        out["per_seed"][name] = [round(float(x), 3) for x in seed_means(grid)]
        out["interval"][name] = bootstrap_interval(grid).rounded()
    won = np.asarray(won, bool).reshape(seeds, -1)
    out["per_seed"]["won"] = [int(x) for x in won.sum(axis=1)]
    return out


__all__ = ["LEVEL", "METHOD", "RESAMPLES", "Interval", "StatsError", "bootstrap_interval",
           "percentile_interval", "resampled_means", "row_statistics", "seed_means"]

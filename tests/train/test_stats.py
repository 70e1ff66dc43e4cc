"""The interval code (train.thesis.stats) against a bootstrap distribution enumerated by hand."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from train.thesis import stats

# two seeds, two missions each: seed means 1 and 6, estimate 3.5
VALUES = [[0.0, 2.0], [4.0, 8.0]]


def _every_resample():
    """All 2^2 seed draws x (2^2)^2 mission draws, each as likely as the others (64)."""
    seeds, missions = [], []
    for s in itertools.product(range(2), repeat=2):
        for m in itertools.product(itertools.product(range(2), repeat=2), repeat=2):
            seeds.append(s)
            missions.append(m)
    return np.array(seeds), np.array(missions)


def test_enumerated_bootstrap_distribution_matches_hand_count():
    means = stats.resampled_means(VALUES, *_every_resample())
    assert means.shape == (64,)
    # by hand: a resampled seed mean is 0/1/2 (seed 0) or 4/6/8 (seed 1) with weights 1/2/1;
    # counting the 64 equally likely resamples of the mean of two such:
    counts = {0.0: 1, 0.5: 4, 1.0: 6, 1.5: 4, 2.0: 3, 2.5: 4, 3.0: 6, 3.5: 8, 4.0: 7, 4.5: 4,
              5.0: 6, 6.0: 6, 7.0: 4, 8.0: 1}
    values, got = np.unique(means, return_counts=True)
    assert dict(zip(values.tolist(), got.tolist(), strict=True)) == counts
    assert means.mean() == pytest.approx(3.5)
    # 2.5% of 64 = 1.6 -> the 2nd smallest (0.5); 97.5% = 62.4 -> the 63rd (7.0)
    assert stats.percentile_interval(means) == (0.5, 7.0)


def test_random_bootstrap_approaches_the_enumerated_one():
    interval = stats.bootstrap_interval(VALUES, resamples=20_000, seed=1)
    assert interval.mean == 3.5 and (interval.seeds, interval.missions) == (2, 2)
    assert interval.low == 0.5 and interval.high == 7.0  # the quantiles fall on 0.5 and 7


def test_percentile_by_hand_on_a_fixed_sample():
    sample = np.arange(1, 41, dtype=float)  # 40 values: 2.5% -> 1st, 97.5% -> 39th
    assert stats.percentile_interval(sample) == (1.0, 39.0)
    assert stats.percentile_interval(sample, level=0.5) == (10.0, 30.0)


def test_constant_and_one_seed_cases():
    flat = stats.bootstrap_interval(np.full((3, 4), 7.0))
    assert (flat.mean, flat.low, flat.high) == (7.0, 7.0, 7.0)
    one = stats.bootstrap_interval([[1.0, 2.0, 3.0, 10.0]], resamples=500)
    assert one.seeds == 1 and one.low < 4.0 < one.high and one.low >= 1.0 and one.high <= 10.0


def test_row_statistics_splits_seed_major_missions():
    reward = [0.0, 2.0, 4.0, 8.0]  # seed 0's missions first
    won = [True, False, True, True]
    row = stats.row_statistics({"reward": reward}, won, seeds=2)
    assert row["per_seed"]["reward"] == [1.0, 6.0]
    assert row["per_seed"]["won"] == [1, 2]
    assert row["interval"]["reward"]["mean"] == 3.5


def test_bad_input_is_named():
    with pytest.raises(stats.StatsError, match="shape"):
        stats.bootstrap_interval([1.0, 2.0])
    with pytest.raises(stats.StatsError, match="NaN"):
        stats.bootstrap_interval([[1.0, np.nan]])
    with pytest.raises(stats.StatsError, match="level"):
        stats.percentile_interval([1.0], level=1.5)
    with pytest.raises(stats.StatsError, match="do not split into 3 seeds"):
        stats.row_statistics({"reward": [1.0, 2.0]}, [True, False], seeds=3)


def test_where_counts_only_the_selected_missions():
    # the steps of finished missions: seed 0 finished only its first (0), seed 1 both (4, 8)
    where = [[True, False], [True, True]]
    assert stats.seed_means(VALUES, where).tolist() == [0.0, 6.0]
    seeds, missions = _every_resample()
    means = stats.resampled_means(VALUES, seeds, missions, where)
    want = []  # by a loop: each drawn seed's mean over its drawn selected missions
    for s_draw, m_draw in zip(seeds, missions, strict=True):
        per_seed = [[VALUES[s][m] for m in ms if where[s][m]] for s, ms in zip(s_draw, m_draw,
                                                                              strict=True)]
        kept = [np.mean(x) for x in per_seed if x]
        want.append(np.mean(kept) if kept else np.nan)
    np.testing.assert_array_equal(means, want)
    assert np.isnan(means).any()  # seed 0 drawn twice with only its unfinished mission
    interval = stats.bootstrap_interval(VALUES, resamples=5000, where=where)
    assert interval.mean == 3.0 and 0.0 <= interval.low < 3.0 < interval.high <= 8.0
    with pytest.raises(stats.StatsError, match="no mission"):
        stats.bootstrap_interval(VALUES, where=[[False, False], [False, False]])
    with pytest.raises(stats.StatsError, match="shape"):
        stats.bootstrap_interval(VALUES, where=[True, False])

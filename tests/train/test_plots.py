"""Learning-curve plots: the smoothing against a direct loop, the drawn data, the seed band."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from train.io.metrics import CsvSink, read_csv, rows_of
from train.io.plots import plot_histories, plot_learning_curve, save_figure, smooth


def reference_smooth(values, window):
    out = []
    for i in range(len(values)):
        chunk = [v for v in values[max(0, i - window + 1) : i + 1] if np.isfinite(v)]
        out.append(sum(chunk) / len(chunk) if chunk else np.nan)
    return np.array(out)


@pytest.mark.parametrize("window", [1, 3, 10])
def test_smooth_matches_a_plain_loop_and_skips_nans(window):
    values = np.random.default_rng(0).normal(size=25)
    values[[0, 1, 7, 8, 9, 10]] = np.nan
    np.testing.assert_allclose(smooth(values, window), reference_smooth(values, window))
    assert np.isnan(smooth(values, window)[0])  # nothing finite yet: stays NaN
    with pytest.raises(ValueError, match="window must be >= 1"):
        smooth(values, 0)


def test_one_seed_draws_raw_and_smoothed_lines():
    steps = np.arange(1, 21) * 100.0
    returns = np.linspace(10, 200, 20)
    ax = plot_learning_curve(steps, returns, label="ppo", window=4)
    raw, smoothed = ax.get_lines()
    np.testing.assert_array_equal(raw.get_xdata(), steps)
    np.testing.assert_array_equal(raw.get_ydata(), returns)
    np.testing.assert_allclose(smoothed.get_ydata(), reference_smooth(returns, 4))
    assert ax.get_xlabel() == "environment steps"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["ppo"]


@pytest.mark.parametrize("band", ["minmax", "std"])
def test_several_seeds_draw_the_mean_and_a_band(band):
    steps = np.arange(10.0)
    seeds = np.stack([np.arange(10.0), np.arange(10.0) + 2, np.arange(10.0) + 7])
    ax = plot_learning_curve(steps, seeds, window=1, band=band)
    (mean_line,) = ax.get_lines()
    np.testing.assert_allclose(mean_line.get_ydata(), np.arange(10.0) + 3)
    (band_patch,) = ax.collections
    ys = band_patch.get_paths()[0].vertices[:, 1]
    spread = (0.0, 7.0) if band == "minmax" else (-np.std([0, 2, 7]) + 3, np.std([0, 2, 7]) + 3)
    assert np.isclose(ys.min(), spread[0]) and np.isclose(ys.max(), 9 + spread[1])


def test_shape_mismatch_is_refused():
    with pytest.raises(ValueError, match=r"returns of shape \(2, 5\) do not match steps"):
        plot_learning_curve(np.arange(4), np.zeros((2, 5)))
    with pytest.raises(ValueError, match="band must be"):
        plot_learning_curve(np.arange(4), np.zeros(4), band="iqr")


def test_histories_from_csv_to_png(tmp_path):
    sink = CsvSink(tmp_path / "metrics.csv")
    columns = {
        "env_steps": np.arange(1.0, 31.0) * 64,
        "ppo/episode_return": np.where(np.arange(30) % 4 == 0, np.nan, np.arange(30.0)),
    }
    sink.write(rows_of(columns, 1))
    history = read_csv(tmp_path / "metrics.csv")
    np.testing.assert_array_equal(history["ppo/episode_return"], columns["ppo/episode_return"])
    shifted = {**history, "ppo/episode_return": history["ppo/episode_return"] + 5}
    figure = plot_histories({"ppo": [history, shifted], "one": [history]}, title="CartPole")
    ax = figure.axes[0]
    assert ax.get_title() == "CartPole"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["ppo", "one"]
    path = save_figure(figure, tmp_path / "plots" / "curve.png")
    with Image.open(path) as image:
        assert image.size == (600, 400)
        pixels = np.asarray(image.convert("RGB")).reshape(-1, 3)
        assert len(np.unique(pixels, axis=0)) > 10  # something was drawn
    bad = {**history, "env_steps": history["env_steps"] * 2}
    with pytest.raises(ValueError, match="run 'ppo' seed 1 has other env steps"):
        plot_histories({"ppo": [history, bad]})

"""Seeds in the experiments' reports: merged curves with a band, the over-seeds table, the
conclusions in table.json and table.md, a row's seeds apart, `jaxbt experiment all`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from train import cli
from train.nodes.evaluate import EvalResult
from train.thesis import exp1, report, rows


def _evaluation(rewards, health):
    n = len(rewards)
    return EvalResult(np.asarray(rewards, float), np.asarray(health, float),
                      np.full(n, 300, np.int64), np.asarray(health, float) > 0)


def test_merge_curves_takes_the_union_of_steps():
    a = {"env_steps": [10.0, 20.0], "mission_return": [1.0, 3.0]}
    b = {"env_steps": [20.0, 30.0], "mission_return": [5.0, 7.0]}
    merged = report.merge_curves([a, b])
    assert merged["env_steps"] == [10.0, 20.0, 30.0]
    assert merged["mission_return"] == [1.0, 4.0, 7.0]
    assert merged["per_seed"] == [[1.0, 3.0, None], [None, 5.0, 7.0]]
    returns = report.curve_returns(merged)
    assert returns.shape == (2, 3) and np.isnan(returns[0, 2])
    assert report.merge_curves([a]) == a and report.merge_curves([]) == {}


def _two_rows():
    """A 2-seed DQN 5 obs row (2 missions a seed) and a Manual row, with a merged curve."""
    curve = report.merge_curves([{"env_steps": [1.0, 2.0], "mission_return": [0.0, 1.0]},
                                 {"env_steps": [1.0, 2.0], "mission_return": [2.0, 3.0]}])
    dqn = exp1.ConfigurationResult(exp1.configuration("DQN 5 obs"),
                                   _evaluation([1900, 1950, 2000, 1980], [20, 19, 20, 18]),
                                   4096, 1.0, curve, seeds=2)
    manual = exp1.ConfigurationResult(exp1.configuration("Manual"),
                                      _evaluation([1000, 1010], [20, 20]))
    return dqn, manual


def test_results_folder_over_seeds_ends_with_the_conclusions(tmp_path):
    dqn, manual = _two_rows()
    report.write_results(tmp_path, [dqn, manual], {"experiment": "exp1", "command": "x"})
    table = json.loads((tmp_path / "table.json").read_text())
    row = table["rows"][0]
    assert row["seeds"] == 2 and row["per_seed"]["reward"] == [1925.0, 1990.0]
    assert row["per_seed"]["won"] == [2, 2] and row["kills"] == 4
    assert row["interval"]["reward"]["low"] >= 1900 and row["interval"]["reward"]["high"] <= 2000
    verdicts = {c["claim"]: c["verdict"] for c in table["conclusions"]}
    assert verdicts["DQN 5 obs surpasses the manually designed agent"] == "holds"
    md = (tmp_path / "table.md").read_text()
    assert "| DQN 5 obs | 2 | 1957.50 [" in md
    assert md.rstrip().splitlines()[-1].startswith("| DQN 5 obs surpasses")
    assert (tmp_path / "learning_curves.png").stat().st_size > 0


def test_figures_and_tables_come_back_from_table_json_alone(tmp_path):
    """What a notebook shows from a committed results folder (table.json, curves.json): the
    tables of table.md, each seed's mean with the interval, the seeds' curves."""
    dqn, manual = _two_rows()
    report.write_results(tmp_path, [dqn, manual], {"experiment": "exp1"})
    table = json.loads((tmp_path / "table.json").read_text())
    assert report.table_json_markdown(table) == (tmp_path / "table.md").read_text()
    for metric in ("reward", "health"):
        path = report.plot_intervals(table["rows"], metric, tmp_path / f"iv_{metric}.png")
        assert path.read_bytes()[:4] == b"\x89PNG"
    assert report.plot_intervals([{"configuration": "x"}], "reward", tmp_path / "n.png") is None
    curves = json.loads((tmp_path / "curves.json").read_text())
    path = report.plot_stored_curves(table["rows"], curves, tmp_path / "curves.png")
    assert path is not None and path.stat().st_size > 0
    assert report.plot_stored_curves(table["rows"], {"Manual": {}}, tmp_path / "c.png") is None


def test_a_rows_seed_apart():
    config = rows.TreeConfiguration("2 types", "dqn", "2 types")
    params = {"A": {"w": np.arange(6.0).reshape(2, 3)}}
    r = rows.TreeResult(config, _evaluation([1, 2, 3, 4], [1, 0, 1, 1]),
                        types=np.array([0, 1, 0, 1]), seeds=2, all_params=params,
                        params={"A": {"w": params["A"]["w"][0]}})
    second = r.seed(1)
    np.testing.assert_array_equal(second.evaluation.reward, [3, 4])
    np.testing.assert_array_equal(second.types, [0, 1])
    np.testing.assert_array_equal(second.params["A"]["w"], [3.0, 4.0, 5.0])
    assert second.seeds == 1
    with pytest.raises(ValueError, match="no seed 2"):
        r.seed(2)


def test_experiment_all_runs_the_registry_and_writes_results_md(tmp_path, monkeypatch,
                                                                capsys):
    assert cli.main(["experiment", "all", "--only", "DQN"]) == 2
    assert "takes no --only" in capsys.readouterr().err
    ran = []

    def fake(args, argv):  # stands in for one experiment: its folder's tables
        ran.append((args.name, args.seeds, args.out))
        out = tmp_path / "res" / args.name
        out.mkdir(parents=True)
        (out / "table.md").write_text(f"table of {args.name}\n")
        (out / "table.json").write_text(json.dumps(
            {"conclusions": [{"verdict": "holds"}, {"verdict": "inconclusive"}]}))
        return 0

    monkeypatch.setattr(cli, "cmd_experiment", fake)
    monkeypatch.setattr(cli, "ALL_EXPERIMENTS", ("exp1", "exp3"))
    target = tmp_path / "docs" / "results.md"
    argv = ["experiment", "all", "--seeds", "3", "--budget", "tiny", "--out",
            str(tmp_path / "res"), "--results-md", str(target)]
    args = cli.build_parser().parse_args(argv)
    assert cli.cmd_experiment_all(args, argv) == 0
    assert [(n, s) for n, s, _ in ran] == [("exp1", 3), ("exp3", 3)]
    text = target.read_text()
    assert "jaxbt experiment all --seeds 3 --budget tiny" in text
    assert "## exp1\n\ntable of exp1" in text and "## exp3" in text
    assert "Conclusions of exp3: 1 holds, 0 does not hold, 1 inconclusive." in text


@pytest.mark.slow
def test_exp2_reuse_over_two_seeds(tmp_path, capsys):
    out = tmp_path / "exp2"
    assert cli.main(["experiment", "exp2", "--budget", "tiny", "--seeds", "2", "--only",
                     "DQN+reuse,Random", "--out", str(out), "--no-progress"]) == 0
    table = json.loads((out / "table.json").read_text())
    reuse, random = table["rows"]
    assert reuse["seeds"] == 2 and len(reuse["per_seed"]["reward"]) == 2
    assert random["seeds"] == 1
    assert table["seeds"] == 2
    files = sorted(p.name for p in (out / "exp1_source" / "checkpoints").iterdir())
    assert files == ["dqn_8_move_stop.jbt", "dqn_8_move_stop.seed1.jbt"]
    claims = [c["claim"] for c in table["conclusions"]]
    assert any(c.startswith("All configurations") for c in claims)

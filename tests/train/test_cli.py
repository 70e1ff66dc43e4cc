"""The `jaxbt` command line: the pre-training demo; train, experiment and eval, tiny budgets."""

from __future__ import annotations

import json

import pytest

from train import cli


def test_tree_only_demo_prints_the_tree_and_a_trace_summary(capsys):
    assert cli.main(["demo", "--tree-only", "--worlds", "8", "--ticks", "2"]) == 0
    out = capsys.readouterr().out
    assert "(enemy close?)" in out and "→ fight" in out
    summary = out.split("how those ticks ended:")[1]
    assert "ticked  success  failure  running" in summary
    assert summary.count("\n├── ") + summary.count("\n└── ") >= 7  # Figure 13's children


def test_bad_arguments_are_refused(capsys):
    with pytest.raises(SystemExit):
        cli.main(["demo", "--worlds", "0"])
    assert "--worlds" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["experiment", "exp7"])
    assert cli.main(["eval"]) == 2
    assert "give one of" in capsys.readouterr().err
    assert cli.main(["train", "Manual"]) == 2
    assert "is not trained" in capsys.readouterr().err
    assert cli.main(["train", "DQN 9 obs"]) == 2
    assert "unknown configuration" in capsys.readouterr().err


def test_eval_manual_prints_its_row(capsys):
    assert cli.main(["eval", "--manual", "--episodes", "4", "--json"]) == 0
    row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert row["configuration"] == "Manual" and row["training_steps"] == 0
    assert row["reward"]["min"] <= row["reward"]["mean"] <= row["reward"]["max"]


def test_experiment_writes_its_results_folder(tmp_path, capsys):
    out = tmp_path / "exp1"
    assert cli.main(["experiment", "exp1", "--budget", "tiny", "--only", "Manual,Random multi",
                     "--out", str(out), "--no-progress"]) == 0
    table = json.loads((out / "table.json").read_text())
    assert [r["configuration"] for r in table["rows"]] == ["Manual", "Random multi"]
    assert table["command"].startswith("jaxbt experiment exp1 --budget tiny")
    assert "| Manual |" in capsys.readouterr().out


@pytest.mark.slow
def test_train_then_eval_the_saved_policy(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["train", "dqn_5_obs", "--budget", "tiny", "--out", str(out),
                     "--no-progress"]) == 0
    trained = json.loads((out / "table.json").read_text())["rows"][0]
    capsys.readouterr()
    ckpt = out / "checkpoints" / "dqn_5_obs.jbt"
    assert cli.main(["eval", str(ckpt), "--episodes", "4", "--json"]) == 0
    row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert row["configuration"] == trained["configuration"] == "DQN 5 obs"

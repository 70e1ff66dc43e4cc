"""The command line with bad input: one line naming the culprit and exit code 2, checked before
any training starts; --debug shows the traceback; a cut experiment resumes where it stopped."""

from __future__ import annotations

import json

import jax
import pytest

from train import cli
from train.io import checkpoint as ck
from train.nodes.trainer import make_tree_trainer
from train.thesis import exp1 as ex
from train.thesis import exp2
from train.thesis.arenas import exp1_worlds


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err  # one line, no traceback
    return err[0]


def _policy(path, overrides=None):
    """An untrained DQN 5 obs policy saved as `jaxbt train` saves one."""
    worlds = exp1_worlds(overrides)
    config = ex.configuration("DQN 5 obs")
    trainer = make_tree_trainer(ex.learning_setup(config, "tiny", worlds))
    params = trainer.init_params(jax.random.key(0))[ex.FIGHT_NODE]
    return ex.save_policy(path, config, trainer, params, worlds)


def _file(name: str, data: bytes):
    def make(folder):
        (folder / name).write_bytes(data)
        return folder / name

    return make


@pytest.mark.parametrize("make,needle", [
    (lambda d: d / "missing.jbt", "no such file"),
    (lambda d: d, "is a directory"),
    (_file("t.jbt", b"JAXBTCKP\x01"), "truncated"),
    (_file("c.jbt", b"x" * 100), "not a jaxbt checkpoint"),
])
def test_eval_of_a_bad_checkpoint_is_one_line(tmp_path, capsys, make, needle):
    path = make(tmp_path)
    assert cli.main(["eval", str(path)]) == 2
    line = _error(capsys)
    assert line.startswith("error: ") and needle in line and str(path) in line


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(ck.CheckpointError, match="no such file"):
        cli.main(["--debug", "eval", str(tmp_path / "missing.jbt")])


def test_paths_are_checked_before_any_training(tmp_path, capsys, monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("training started before the paths were checked")

    monkeypatch.setattr(exp2, "run_exp2", never)
    monkeypatch.setattr(ex, "run_experiment", never)
    assert cli.main(["experiment", "exp2", "--checkpoint", str(tmp_path / "typo.jbt")]) == 2
    assert "typo.jbt: no such file" in _error(capsys)
    afile = tmp_path / "a_file"
    afile.write_text("x")
    assert cli.main(["experiment", "exp1", "--out", str(afile)]) == 2
    assert "exists and is not a folder" in _error(capsys)
    assert cli.main(["demo", "--out", str(afile)]) == 2
    assert "--out" in _error(capsys)
    state = ck.save_checkpoint(tmp_path / "state.jbt", {"x": jax.numpy.zeros(2)}, step=1)
    assert cli.main(["experiment", "exp2", "--checkpoint", str(state)]) == 2
    assert "not a policy's parameters" in _error(capsys)


@pytest.mark.parametrize("argv,needle", [
    (["eval", "--manual", "--episodes", "0"], "--episodes"),
    (["eval", "--manual", "--episodes", "-2"], "--episodes"),
    (["train", "DQN 5 obs", "--steps", "ten"], "--steps"),
])
def test_nonsense_numbers_are_refused_by_argparse(capsys, argv, needle):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(argv)
    assert exit_info.value.code == 2
    assert needle in capsys.readouterr().err


def test_too_few_steps_is_one_line(tmp_path, capsys):
    assert cli.main(["train", "DQN 5 obs", "--steps", "1", "--budget", "tiny", "--out",
                     str(tmp_path), "--no-progress"]) == 2
    assert "less than one update" in _error(capsys)


def test_a_policy_file_never_chooses_its_arena(tmp_path, capsys):
    path = _policy(tmp_path / "p.jbt")  # trained in Experiment 1's arena
    with pytest.raises(ex.ExperimentError, match=r"differing: \['agent_max_health'"):
        ex.load_policy(path, worlds=exp1_worlds({**ex.EXP1_OVERRIDES,
                                                 "agent_max_health": 1e6}))
    assert cli.main(["eval", str(path), "--sim-defaults", "--episodes", "1"]) == 2
    assert "trained in an arena with overrides" in _error(capsys)
    forged = ck.read_checkpoint_info(path)["meta"]
    assert forged["overrides"] == ex.EXP1_OVERRIDES


def test_a_cut_experiment_resumes_with_the_same_table(tmp_path, capsys):
    names = ["Manual", "Random"]
    whole = ex.run_experiment("exp1", tmp_path / "whole", "tiny", names, progress=False)
    cut = tmp_path / "cut"
    ex.run_experiment("exp1", cut, "tiny", names[:1], progress=False)  # stopped after a row
    rows = json.loads((cut / "table.json").read_text())["rows"]
    assert [r["configuration"] for r in rows] == ["Manual"]
    resumed = ex.run_experiment("exp1", cut, "tiny", names, progress=False, resume=True)
    assert resumed == whole
    with pytest.raises(ValueError, match="seed=0, this run has seed=1"):
        ex.run_experiment("exp1", cut, "tiny", names, seed=1, progress=False, resume=True)
    with pytest.raises(ValueError, match="do not begin this run's"):
        ex.run_experiment("exp1", cut, "tiny", ["Random", "Manual"], progress=False,
                          resume=True)

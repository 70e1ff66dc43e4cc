"""Validation during training (train.nodes.validation): the schedule, each seed keeping the
parameters of its best validation, and `train_seeds` returning exactly the parameters the run
had after the update each seed's best validation came after (also across a resume)."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from train.algos.dqn import DQNConfig
from train.nodes import probes as tp
from train.nodes import seeds as sd
from train.nodes import validation as va
from train.nodes.learners import NodeLearner
from train.nodes.trainer import TreeConfig, TreeLearningSetup
from train.thesis.budgets import Budget, ExperimentError

DQN = DQNConfig(widths=(8,), learning_rate=3e-3, batch_size=32, gradient_steps=2,
                learning_starts=16, target_update_interval=64, exploration_fraction=0.5)
# 3 chunks of 2 updates
CONFIG = TreeConfig(num_worlds=8, rollout_steps=4, total_steps=8 * 4 * 6, updates_per_call=2,
                    pool_size=8)
SEEDS = (5, 6)


def _setup() -> TreeLearningSetup:
    return TreeLearningSetup(tp.two_node_tree("A", "B"), tp.side_world(6),
                             {"A": NodeLearner(DQN, tp.hit_reward),
                              "B": NodeLearner(DQN, tp.hit_reward)}, CONFIG,
                             mission_reward=tp.hit_reward)


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def test_schedule_counts_back_from_the_last_chunk():
    assert va.ValidationSchedule(every=4, start=0.5).chunks(32) == (16, 20, 24, 28, 32)
    assert va.ValidationSchedule(every=3, start=0.5).chunks(10) == (7, 10)
    assert va.ValidationSchedule(every=1, start=0.0).chunks(3) == (1, 2, 3)
    assert va.ValidationSchedule(every=8, start=0.9).chunks(4) == (4,)  # the last, always
    for bad in ({"every": 0}, {"every": 1.5}, {"start": 1.5}, {"start": -0.1}):
        with pytest.raises(va.ValidationError, match=next(iter(bad))):
            va.ValidationSchedule(**bad)
    with pytest.raises(ExperimentError, match="every"):
        Budget(validation_every=0)
    with pytest.raises(ExperimentError, match="validation_episodes"):
        Budget(validation_episodes=-1)


class _State:
    def __init__(self, w):
        self.params = {"w": np.asarray(w, np.float32)}


def test_each_seed_keeps_its_best_a_tie_goes_to_the_later_and_nan_never_wins(tmp_path):
    scores = iter([[1.0, np.nan, 2.0], [3.0, np.nan, 2.0], [2.0, 5.0, np.nan]])
    best = va.BestParams(lambda params: next(scores), va.ValidationSchedule(1, 0.0), 2, 6, 3,
                         tmp_path / "best.jbt")
    for done in range(1, 7):  # validations after updates 2, 4 and 6
        best(_State(np.full((3, 2), done)), done)
    np.testing.assert_array_equal(best.params["w"][:, 0], [4, 6, 4])
    record = best.record()
    np.testing.assert_array_equal(record.updates, [2, 4, 6])
    np.testing.assert_array_equal(record.chosen_updates, [4, 6, 4])
    np.testing.assert_allclose(record.scores[:, 0], [1, 3, 2])
    np.testing.assert_allclose(best.best_scores(), [3, 5, 2])
    # what was written after the last validation reads back the same
    again = va.BestParams(lambda p: None, va.ValidationSchedule(1, 0.0), 2, 6, 3,
                          tmp_path / "best.jbt")
    again.resume({"w": np.zeros((3, 2), np.float32)})
    np.testing.assert_array_equal(again.params["w"], best.params["w"])
    np.testing.assert_array_equal(again.record().chosen_updates, [4, 6, 4])
    other = va.BestParams(lambda p: None, va.ValidationSchedule(2, 0.0), 2, 6, 3,
                          tmp_path / "best.jbt")
    with pytest.raises(va.ValidationError, match="best.jbt"):
        other.resume({"w": np.zeros((3, 2), np.float32)})


def test_a_score_of_the_wrong_shape_is_refused():
    best = va.BestParams(lambda p: np.zeros(3), va.ValidationSchedule(1, 0.0), 1, 1, 2)
    with pytest.raises(va.ValidationError, match=r"one score per seed \(2,\)"):
        best(_State(np.zeros((2, 1))), 1)


def _scripted(table):
    """A score factory whose scores return the rows of `table` in turn (one table for every
    score it makes), recording the parameters they were given."""
    seen = []
    rows = iter(table)

    def make_score(trainer):
        assert trainer.tree is not None

        def score(params):
            seen.append(jax.device_get(params))
            return np.asarray(next(rows))
        return score
    return make_score, seen


@pytest.fixture(scope="module")
def selected():
    make_score, seen = _scripted([[5.0, 1.0], [4.0, 2.0], [4.5, 3.0]])
    validation = va.Validation(make_score, va.ValidationSchedule(every=1, start=0.0))
    result = sd.train_seeds(_setup(), sd.seed_keys(SEEDS), progress=False,
                            validation=validation)
    return result, seen


def test_train_seeds_returns_each_seeds_best_validated_parameters(selected):
    result, seen = selected
    assert len(seen) == 3
    np.testing.assert_array_equal(result.validation.updates, [2, 4, 6])
    np.testing.assert_array_equal(result.validation.chosen_updates, [2, 6])
    # seed 0 kept what the run had after update 2 (the first validation's parameters),
    # seed 1 what it ended with
    first = sd.train_seeds(_setup(), sd.seed_keys(SEEDS), progress=False, stop_after=2)
    for got, early, final in zip(_leaves(result.params), _leaves(first.state.params),
                                 _leaves(result.final_params), strict=True):
        np.testing.assert_array_equal(got[0], early[0])
        np.testing.assert_array_equal(got[1], final[1])
    assert any(not np.array_equal(a[0], b[0]) for a, b in
               zip(_leaves(result.params), _leaves(result.final_params), strict=True))
    for got, given in zip(_leaves(seen[0]), _leaves(first.state.params), strict=True):
        np.testing.assert_array_equal(got, given)


def test_a_resumed_run_selects_as_the_uncut_run(selected, tmp_path):
    result, _ = selected
    make_score, _ = _scripted([[5.0, 1.0]])
    validation = va.Validation(make_score, va.ValidationSchedule(every=1, start=0.0))
    sd.train_seeds(_setup(), sd.seed_keys(SEEDS), checkpoint_dir=tmp_path, progress=False,
                   stop_after=2, validation=validation)
    assert (tmp_path / va.BEST_NAME).exists()
    make_score, seen = _scripted([[4.0, 2.0], [4.5, 3.0]])
    rest = sd.train_seeds(_setup(), sd.seed_keys(SEEDS), checkpoint_dir=tmp_path,
                          progress=False, resume=True,
                          validation=va.Validation(make_score, validation.schedule))
    assert len(seen) == 2
    np.testing.assert_array_equal(rest.validation.chosen_updates, [2, 6])
    for a, b in zip(_leaves(rest.params), _leaves(result.params), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_rows_validation_is_reported_in_its_table_and_figure(tmp_path):
    from train.thesis import exp1 as ex
    from train.thesis import report
    from train.thesis.budgets import replace_budget

    record = va.ValidationRecord(np.array([4, 8]), np.array([[1.0, 7.0], [3.0, 2.0]]),
                                 np.array([1, 0]))
    v = ex.validation_json(record, replace_budget("tiny", validation_episodes=6), 100)
    assert v == {"missions": 6, "env_steps": [400, 800], "updates": [4, 8],
                 "chosen_updates": [8, 4], "scores": [[1.0, 7.0], [3.0, 2.0]]}
    assert ex.validation_json(None, replace_budget("tiny"), 100) is None
    rows = [{"configuration": "DQN", "kind": "dqn", "validation": v},
            {"configuration": "Manual", "kind": "manual"}]
    md = report.validation_markdown(rows)
    assert "| DQN | 6 | 4, 8 | 8, 4 | 3.0, 7.0 |" in md and "Manual" not in md
    assert report.validation_markdown(rows[1:]) == ""
    curves = {"DQN": {"env_steps": [100.0, 500.0, 900.0], "mission_return": [0.0, 1.0, 2.0]}}
    assert report.plot_stored_curves(rows, curves, tmp_path / "curves.png").exists()


class _StopError(Exception):
    pass


@pytest.mark.parametrize("where", ["exp1", "rows"])
def test_the_fighting_runners_validate_as_their_budget_says(monkeypatch, where):
    from train.thesis import exp1 as ex
    from train.thesis import exp2, rows
    from train.thesis.budgets import replace_budget

    given = []

    def fake_train_seeds(setup, keys, **kw):
        given.append(kw["validation"])
        raise _StopError

    module = ex if where == "exp1" else rows
    monkeypatch.setattr(module, "train_seeds", fake_train_seeds)
    for budget in (replace_budget("tiny"), replace_budget("tiny", validation_episodes=3,
                                                         validation_every=2),
                   replace_budget("tiny", validation_episodes=3, retries=2)):
        with pytest.raises(_StopError):
            if where == "exp1":
                ex.train_configuration(ex.configuration("DQN 5 obs"), budget,
                                       jax.random.key(0), progress=False)
            else:
                rows.train_row(exp2.EXP2[0], exp2.exp2_worlds(), budget, jax.random.key(0),
                               None, False, typed=False)
    assert given[0] is None
    assert given[1].schedule == va.ValidationSchedule(every=2, start=0.5)
    assert given[1].retry is None and given[2].retry == va.Retry(ex.STALLED_SCORE, 2)


def test_experiment_3_does_not_retry(monkeypatch, tmp_path):
    from train.thesis import exp3, rows
    from train.thesis.budgets import replace_budget

    given = []

    def fake_train_row(config, worlds, budget, *args, **kw):
        given.append(budget)
        raise _StopError

    monkeypatch.setattr(rows, "train_row", fake_train_row)
    with pytest.raises(_StopError):
        exp3.run_exp3(tmp_path, replace_budget("tiny", validation_episodes=3, retries=2),
                      configs=["2 types"], progress=False, sampling="rotation")
    assert given[0].retries == 0 and given[0].validation_episodes == 3


def test_the_cli_sets_the_validation_missions():
    from train import cli

    parser = cli.build_parser()
    args = parser.parse_args(["experiment", "exp1", "--budget", "tiny", "--validate", "7",
                              "--retries", "3"])
    assert cli._budget(args, "quick").validation_episodes == 7
    assert cli._budget(args, "quick").retries == 3
    with pytest.raises(ExperimentError, match="retries"):
        cli._budget(parser.parse_args(["experiment", "exp1", "--retries", "-1"]), "quick")


def test_a_multi_process_run_warns_and_keeps_the_last_parameters(monkeypatch, selected):
    result, _ = selected
    monkeypatch.setattr(sd, "_processes", lambda: 2)
    make_score, seen = _scripted([[9.0, 9.0]] * 3)
    with pytest.warns(UserWarning, match="2; every seed keeps its last parameters"):
        plain = sd.train_seeds(_setup(), sd.seed_keys(SEEDS), progress=False,
                               validation=va.Validation(make_score, va.ValidationSchedule(1, 0)))
    assert seen == [] and plain.validation is None
    for a, b in zip(_leaves(plain.params), _leaves(result.final_params), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_retry_trains_low_seeds_again_and_keeps_their_best_attempt(selected):
    result, _ = selected
    # first run: seed 0's best is 5, seed 1's is 3 (below 3.5): seed 1 trains again; its
    # attempt 1 peaks at 2 (kept: the first run's 3) and attempt 2 at 6 after update 4
    make_score, seen = _scripted([[5.0, 1.0], [4.0, 2.0], [4.5, 3.0],
                                  [1.0], [2.0], [0.0], [-1.0], [6.0], [0.5]])
    retry = va.Retry(below=3.5, attempts=3)
    validation = va.Validation(make_score, va.ValidationSchedule(every=1, start=0.0), retry)
    keys = sd.seed_keys(SEEDS)
    got = sd.train_seeds(_setup(), keys, progress=False, validation=validation)
    assert len(seen) == 9  # seed 1 reached 6 on attempt 2: no third retry
    record = got.validation
    np.testing.assert_array_equal(record.attempts, [1, 3])
    np.testing.assert_array_equal(record.kept, [0, 2])
    np.testing.assert_array_equal(record.best_scores(), [5.0, 6.0])
    np.testing.assert_array_equal(record.scores, [[5.0, -1.0], [4.0, 6.0], [4.5, 0.5]])
    np.testing.assert_array_equal(record.chosen_updates, [2, 4])
    assert record.to_json()["attempts"] == [1, 3] and record.to_json()["kept_attempt"] == [0, 2]
    # seed 0 is the first run's; seed 1 is a one-seed run from attempt 2's key, after update 4
    again = sd.train_seeds(_setup(), va.retry_keys(keys[1:], 2), progress=False, stop_after=4)
    for g, first, second in zip(_leaves(got.params), _leaves(result.params),
                                _leaves(again.state.params), strict=True):
        np.testing.assert_array_equal(g[0], first[0])
        np.testing.assert_allclose(g[1], second[0], rtol=1e-6, atol=1e-6)
    data = [np.asarray(jax.random.key_data(k)) for k in
            (keys, va.retry_keys(keys, 1), va.retry_keys(keys, 2))]
    assert len({d.tobytes() for row in data for d in row}) == 6  # every attempt's keys differ


def test_retry_settings_are_checked_and_non_finite_scores_count_as_low():
    retry = va.Retry(below=0.0)
    np.testing.assert_array_equal(retry.stalled(np.array([1.0, 0.0, -0.5, np.nan, np.inf])),
                                  [False, False, True, True, True])
    # a later score wins a tie; a non-finite one never replaces a finite one
    np.testing.assert_array_equal(
        va.scores_improve(np.array([1.0, 2.0, np.nan, np.nan, 3.0]),
                          np.array([1.0, 3.0, 1.0, np.nan, np.nan])),
        [True, False, False, True, True])
    for bad in ({"below": np.nan}, {"below": 0.0, "attempts": 0},
                {"below": 0.0, "attempts": 1.5}, {"below": 0.0, "attempts": True}):
        with pytest.raises(va.ValidationError, match="Retry"):
            va.Retry(**bad)


def test_a_retried_rows_runs_are_reported():
    from train.thesis import exp1 as ex
    from train.thesis import report
    from train.thesis.budgets import replace_budget

    record = va.ValidationRecord(np.array([4, 8]), np.array([[1.0, 7.0], [3.0, 2.0]]),
                                 np.array([1, 0]), np.array([1, 3]), np.array([0, 2]))
    np.testing.assert_array_equal(record.best_scores(), [3.0, 7.0])
    v = ex.validation_json(record, replace_budget("tiny", validation_episodes=6), 100)
    assert v["attempts"] == [1, 3] and v["kept_attempt"] == [0, 2]
    md = report.validation_markdown([{"configuration": "DQN", "kind": "dqn", "validation": v}])
    assert "Training runs per seed (kept) |" in md
    assert "| DQN | 6 | 4, 8 | 8, 4 | 3.0, 7.0 | 1 (1), 3 (3) |" in md

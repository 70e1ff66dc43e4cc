"""Experiment 1's registry, budgets, results folder and runner (tiny budgets)."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest
from PIL import Image

from train.nodes.evaluate import EvalResult
from train.thesis import exp1 as ex
from train.thesis.arenas import EXP1_OVERRIDES, exp1_worlds
from train.thesis.budgets import BUDGETS, Budget, ExperimentError, budget_of, replace_budget

THESIS_ROWS = ["DQN", "DQN 5 obs", "DQN continuous", "DQN 4 obs continuous", "DQN 8 move",
               "DQN 8 move stop", "PPO", "PPO 5 obs", "PPO continuous", "PPO 4 obs continuous",
               "PPO multi", "Manual", "Random", "Random multi"]


def test_registry_has_table_3_in_order():
    assert [c.name for c in ex.EXP1] == THESIS_ROWS
    assert ex.configuration("dqn_5_obs").name == "DQN 5 obs"
    assert ex.configuration("PPO MULTI").actions == "multi"
    with pytest.raises(ExperimentError, match="unknown configuration 'DQN 6 obs'"):
        ex.configuration("DQN 6 obs")
    with pytest.raises(ExperimentError, match="unknown experiment 'exp9'"):
        ex.experiment_configurations("exp9")


def test_bad_configurations_are_refused_when_built():
    with pytest.raises(ExperimentError, match="kind must be one of"):
        ex.Configuration("A3C", "a3c")
    with pytest.raises(ExperimentError, match="DQN takes a Discrete"):
        ex.Configuration("DQN multi", "dqn", "5 obs", "multi")
    with pytest.raises(ExperimentError, match="Budget.num_worlds"):
        Budget(num_worlds=0)
    with pytest.raises(ExperimentError, match="unknown budget 'huge'"):
        budget_of("huge")


@pytest.mark.parametrize("kind", ["dqn", "ppo"])
def test_budget_rounds_to_whole_calls(kind):
    b = Budget(total_steps=100_000, num_worlds=64, dqn_rollout_steps=8, ppo_rollout_steps=32,
                  updates_per_call=4)
    cfg = b.tree_config(kind)
    per_call = 64 * (8 if kind == "dqn" else 32) * 4
    assert cfg.total_steps == (100_000 // per_call) * per_call
    assert cfg.num_updates % cfg.updates_per_call == 0


def test_learning_setups_build_for_every_learned_row():
    for c in ex.EXP1:
        if c.learned:
            setup = ex.learning_setup(c, "tiny")
            assert set(setup.learners) == {"Fight"}
            assert setup.learners["Fight"].kind == c.kind
        else:
            with pytest.raises(ExperimentError, match="is not trained"):
                ex.learning_setup(c, "tiny")


def test_ppo_multi_anneals_its_entropy_bonus_and_the_single_head_rows_keep_the_thesiss():
    budget = budget_of("quick")
    for c in ex.EXP1:
        if c.kind != "ppo":
            continue
        cfg = ex.learning_setup(c, budget).learners["Fight"].algorithm
        # the values measured in docs/results.md "Session 20", not a copy of the lookup
        start, end = (0.2, 0.01) if c.name == "PPO multi" else (0.01, None)
        assert (cfg.ent_coef, cfg.ent_coef_final) == (start, end), c.name
        last = cfg.total_grad_steps
        # the schedule spans the node's run: the rate's anneal and the bonus's end together
        assert cfg.total_timesteps == budget.total_steps
        assert float(cfg.entropy_coef(np.int32(last))) == pytest.approx(
            start if end is None else end)
        assert float(cfg.entropy_coef(np.int32(0))) == pytest.approx(start)


def test_fast_dqn_settings_learn_from_the_unscaled_reward_at_replay_ratio_2():
    budget = replace_budget("quick", num_worlds=1024, pool_size=64)
    setup = ex.learning_setup(ex.configuration("DQN 5 obs"), budget, dqn_settings="fast")
    learner = setup.learners["Fight"]
    cfg = learner.algorithm
    chunk = budget.num_worlds * budget.dqn_rollout_steps
    assert learner.reward_scale == ex.FAST_DQN_REWARD_SCALE == 1.0
    assert cfg.gradient_steps * cfg.batch_size == 2 * chunk
    assert not cfg.dueling and not cfg.double_q
    assert cfg.target_update_interval == cfg.learning_starts == chunk
    exp1 = ex.learning_setup(ex.configuration("DQN 5 obs"), budget).learners["Fight"]
    assert exp1.reward_scale == ex.DQN_REWARD_SCALE and exp1.algorithm.dueling
    ppo = ex.learning_setup(ex.configuration("PPO 5 obs"), budget, dqn_settings="fast")
    assert ppo.learners["Fight"].kind == "ppo"  # the DQN settings leave PPO rows alone
    with pytest.raises(ExperimentError, match="dqn_settings"):
        ex.learning_setup(ex.configuration("DQN 5 obs"), budget, dqn_settings="fastest")


def test_evaluation_params_say_how_each_node_acts():
    from train.nodes.trainer import make_tree_trainer

    trainer = make_tree_trainer(ex.learning_setup(ex.configuration("DQN 5 obs"), "tiny"))
    params = trainer.init_params(jax.random.key(0))
    softmax = ex.evaluation_params(trainer, params, "predict", 0.25)["Fight"]
    assert float(softmax["temperature"]) == pytest.approx(0.25)
    default = ex.evaluation_params(trainer, params, "predict")["Fight"]
    assert float(default["temperature"]) == pytest.approx(ex.PREDICT_TEMPERATURE)
    trained = ex.evaluation_params(trainer, params, "as_trained")["Fight"]
    assert "temperature" not in trained
    assert float(trained["explore"]) == pytest.approx(
        trainer.learners["Fight"].config.exploration_final_eps)
    assert float(ex.evaluation_params(trainer, params, "greedy")["Fight"]["explore"]) == 0.0
    with pytest.raises(ExperimentError, match="temperature"):
        ex.evaluation_params(trainer, params, "predict", 0.0)
    per_node = ex.evaluation_params(trainer, params, "predict", {"Fight": 3.0})["Fight"]
    assert float(per_node["temperature"]) == pytest.approx(3.0)
    with pytest.raises(ExperimentError, match="'Fight'"):
        ex.evaluation_params(trainer, params, "predict", {"Other": 3.0})
    with pytest.raises(ExperimentError, match="temperature"):
        ex.evaluation_params(trainer, params, "predict", {"Fight": -1.0})


def test_fight_validation_scores_each_seed_as_the_table_evaluates_it_on_other_missions():
    from train.nodes.evaluate import shared_evaluators
    from train.nodes.seeds import stack_seeds
    from train.nodes.trainer import make_tree_trainer
    from train.thesis.rewards import fight_reward

    assert ex.fight_validation(budget_of("tiny"), jax.random.key(0)) is None  # 0 missions
    budget = replace_budget("tiny", validation_episodes=3)
    trainer = make_tree_trainer(ex.learning_setup(ex.configuration("DQN 5 obs"), budget))
    params = stack_seeds([trainer.init_params(jax.random.key(s)) for s in (0, 1)])
    eval_key = jax.random.key(4)
    built = []

    def counted(tree, n):  # shared_evaluators, recording each program it hands out
        built.append((tree, n, shared(tree, n)))
        return built[-1][2]
    shared = shared_evaluators(trainer.setup.env, fight_reward)
    validation = ex.fight_validation(budget, eval_key, evaluators=counted)
    assert validation.schedule == budget.validation_schedule()
    scores = validation.make_score(trainer)(params)
    missions = jax.random.fold_in(eval_key, ex.VALIDATION_STREAM)
    played = ex.evaluate_policies(trainer, params, 3, missions, budget.eval_mode)
    np.testing.assert_allclose(scores, [e.reward.mean() for e in played], rtol=1e-6)
    assert not np.array_equal(jax.random.key_data(missions), jax.random.key_data(eval_key))
    # the table's evaluation through the same evaluators plays validation's compiled program
    again = ex.evaluate_policies(trainer, params, 3, missions, budget.eval_mode,
                                 evaluators=counted)
    assert [b[:2] for b in built] == [(trainer.tree, 3)] * 2 and built[0][2] is built[1][2]
    np.testing.assert_array_equal([e.reward for e in again], [e.reward for e in played])


def test_experiments_2_and_3_evaluate_at_experiment_1s_temperature():
    """One rule reads every fighting experiment's DQN Q-values: a softmax at one tick of
    Table 2's reward (Experiment 1's), not SB2's one reward unit."""
    from train.nodes.trainer import make_tree_trainer
    from train.thesis import exp2, rows
    from train.thesis.arenas import exp2_worlds
    from train.thesis.rewards import fight_reward

    assert abs(fight_reward.step) == pytest.approx(ex.EXP1_TEMPERATURE)
    assert ex.EXP1_TEMPERATURE != ex.PREDICT_TEMPERATURE
    config = exp2.configurations(["DQN"])[0]
    trainer = make_tree_trainer(rows.setup(config.build(), exp2_worlds(), config.nodes,
                                           budget_of("tiny")))
    params = trainer.init_params(jax.random.key(0))
    tick = rows.tick_params(trainer, params, "predict")[exp2.CONTROL_NODE]
    assert float(tick["temperature"]) == pytest.approx(ex.EXP1_TEMPERATURE)
    assert "temperature" not in rows.tick_params(trainer, params, "as_trained")[
        exp2.CONTROL_NODE]


def _fake_result(config, rng):
    n = 7
    reward = rng.normal(100.0, 50.0, n)
    health = rng.uniform(0.0, 20.0, n)
    steps = rng.integers(100, 1000, n)
    ev = EvalResult(reward, health, steps, health > 5)
    curve = ({"env_steps": [1.0, 2.0, 3.0], "mission_return": [-1.0, 0.0, 2.0]}
             if config.learned else {})
    return ex.ConfigurationResult(config, ev, 1000 if config.learned else 0, 1.0, curve)


def test_results_folder_has_every_row_and_figure(tmp_path):
    from train.thesis.report import write_results

    rng = np.random.default_rng(0)
    results = [_fake_result(c, rng) for c in ex.EXP1]
    paths = write_results(tmp_path, results, {"experiment": "exp1", "command": "jaxbt x",
                                              "scenario": "skeleton_arena", "overrides": {}})
    table = json.loads((tmp_path / "table.json").read_text())
    assert [r["configuration"] for r in table["rows"]] == THESIS_ROWS
    for row, r in zip(table["rows"], results, strict=True):
        for metric in ("reward", "health", "steps"):
            values = np.asarray(getattr(r.evaluation, metric), float)
            assert row[metric] == pytest.approx(
                {"max": values.max(), "min": values.min(), "mean": values.mean()})
        assert row["training_steps"] == (1000 if r.config.learned else 0)
        assert row["kills"] == int(np.sum(r.evaluation.terminated & (r.evaluation.health > 0)))
    md = (tmp_path / "table.md").read_text()
    assert "`jaxbt x`" in md and all(f"| {n} |" in md for n in THESIS_ROWS)
    episodes = json.loads((tmp_path / "episodes.json").read_text())
    assert episodes["Manual"]["reward"] == pytest.approx(results[11].evaluation.reward.tolist())
    for name in ("learning_curves.png", "box_reward.png", "box_health.png", "box_steps.png"):
        with Image.open(paths[name]) as img:
            assert img.size[0] > 100 and img.size[1] > 100


def test_run_experiment_fixed_rows_on_the_sim(tmp_path):
    rows = ex.run_experiment("exp1", tmp_path, "tiny", ["Manual", "Random multi"], seed=3,
                             progress=False, command="pytest")
    table = json.loads((tmp_path / "table.json").read_text())
    assert table["overrides"] == EXP1_OVERRIDES and table["command"] == "pytest"
    assert [r["configuration"] for r in table["rows"]] == ["Manual", "Random multi"] == [
        r["configuration"] for r in rows]
    for r in rows:
        assert r["training_steps"] == 0
        assert 0 <= r["health"]["min"] <= r["health"]["mean"] <= r["health"]["max"] <= 20
        assert 1 <= r["steps"]["min"] <= r["steps"]["max"] <= 1000
    episodes = json.loads((tmp_path / "episodes.json").read_text())
    assert len(episodes["Manual"]["reward"]) == BUDGETS["tiny"].eval_episodes


@pytest.mark.slow
def test_learned_row_trains_saves_and_reloads(tmp_path):
    rows = ex.run_experiment("exp1", tmp_path, "tiny", ["DQN 5 obs"], progress=False)
    assert rows[0]["training_steps"] == BUDGETS["tiny"].tree_config("dqn").total_steps
    config, trainer, params = ex.load_policy(tmp_path / "checkpoints" / "dqn_5_obs.jbt")
    assert config.name == "DQN 5 obs"
    # the same policy, evaluated again with the run's evaluation key, gives the same table
    again = ex.evaluate_policy(trainer, {"Fight": params}, BUDGETS["tiny"].eval_episodes,
                               jax.random.split(jax.random.split(jax.random.key(0), 1)[0])[1])
    summary = again.summary()
    for k in ("reward", "health", "steps"):
        assert summary[k] == pytest.approx({m: rows[0][k][m] for m in summary[k]}), k


@pytest.mark.slow
def test_manual_kills_reliably_and_random_does_not():
    worlds = exp1_worlds()
    manual = ex.evaluate_fixed(ex.configuration("Manual"), worlds, 50, jax.random.key(0))
    random = ex.evaluate_fixed(ex.configuration("Random"), worlds, 50, jax.random.key(0))
    manual_kills = np.sum(manual.terminated & (manual.health > 0))
    random_kills = np.sum(random.terminated & (random.health > 0))
    assert manual_kills >= 45 and random_kills <= 10
    assert manual.reward.mean() > random.reward.mean() + 1000


def test_ordering_against_the_thesis():
    from train.thesis.report import ordering_markdown

    def row(name, mean, steps=0):
        return {"configuration": name, "reward": {"mean": mean}, "training_steps": steps}

    rows = [row("DQN 5 obs", 1200.0, 10), row("PPO", -500.0, 10), row("Manual", 1000.0),
            row("Random", -400.0)]
    md = ordering_markdown(rows, ex.THESIS_MEAN_REWARD)
    # ours: DQN 5 obs, Manual, Random, PPO; thesis: DQN 5 obs 1809, Manual 1652, PPO 1556, Random
    assert "| DQN 5 obs | 1200.0 | 1 | 1809.5 | 1 |" in md
    assert "| PPO | -500.0 | 4 | 1555.6 | 3 |" in md
    assert "| Random | -400.0 | 3 | -774.9 | 4 |" in md
    assert "beating Manual (1000.0): 1 of 2 (DQN 5 obs)" in md
    assert "beating Random (-400.0): 1 of 2 (DQN 5 obs)" in md

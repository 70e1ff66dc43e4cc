"""Experiment 2: the Move-with-jump sub-tree, the control-flow trees' spaces (reuse needs
Experiment 1's), the registry and claims; the whole runner on a tiny budget under --slow."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _fight_obs import batch_obs

import sims
from jaxbt import compile as compile_tree
from jaxbt.learning import action_space, observation_space
from sims.commands import COMPASS
from train.thesis import exp1 as ex
from train.thesis import exp2
from train.thesis.arenas import exp2_worlds
from train.thesis.budgets import ExperimentError, budget_of
from train.thesis.leaves import move_with_jump, turn_towards_enemy
from train.thesis.rewards import fight_reward
from train.thesis.rows import EXPERIMENT1_DQN, NodeTraining
from train.thesis.rows import setup as tree_setup


def _tick(node, obs):
    tree = compile_tree(node, obs=jax.tree.map(lambda x: x[0], obs),
                        command=sims.commands.noop())
    n = obs["enemy_close"].shape[0]
    return jax.vmap(tree.tick, in_axes=(None, 0, 0, 0))(
        None, jax.vmap(lambda _: tree.init())(jnp.arange(n)), obs,
        jax.random.split(jax.random.key(0), n))


def test_registry_is_table_4_plus_random():
    assert [c.name for c in exp2.EXP2] == ["DQN", "DQN+turn", "DQN+reuse", "DQN+reuse+turn",
                                           "Manual", "Random"]
    assert exp2.configurations(["dqn+reuse"])[0].kind == "reuse"
    with pytest.raises(ExperimentError, match="unknown configuration 'PPO'"):
        exp2.configurations(["PPO"])


@pytest.mark.parametrize("direction", ["N", "E", "SW"])
def test_move_with_jump_jumps_exactly_when_blocked(direction):
    obs = batch_obs(jax.random.key(1), 256)
    out = _tick(move_with_jump(direction), obs)
    i = COMPASS.index(direction)
    blocked = np.asarray(obs["blocked"])[:, i]
    np.testing.assert_array_equal(np.asarray(out.command["jump"]), blocked)
    f, s = {"N": (1, 0), "E": (0, 1), "SW": (-1, -1)}[direction]
    assert (np.asarray(out.command["forward"]) == f).all()
    assert (np.asarray(out.command["strafe"]) == s).all()
    assert blocked.any() and (~blocked).any()


def test_control_node_has_the_8_move_stop_spaces_so_its_policy_fits():
    fight = ex.learning_tree("5 obs", "8 move stop").children[1]
    for turn in (False, True):
        control = exp2.control_node(turn)
        assert observation_space(control) == observation_space(fight)
        assert action_space(control) == action_space(fight)
        moves = [c.name for c in control.children[:8]]
        assert moves == [f"Move with jump: {d}" for d in COMPASS]
        names = [c.name for c in control.children[8:]]
        assert names[0] == "stop move" and names[2:] == ["start attack (1 tick)",
                                                          "stop attack (1 tick)"]
        assert names[1] == ("turn branch" if turn else "target enemy (1 tick)")


def test_turn_branch_turns_until_targeted():
    obs = batch_obs(jax.random.key(2), 256)
    out = _tick(turn_towards_enemy(stop_motion=True), obs)
    targeted = np.asarray(obs["enemy_targeted"])
    np.testing.assert_array_equal(np.asarray(out.command["turn_to_enemy"]), ~targeted)
    from jaxbt import RUNNING, SUCCESS
    np.testing.assert_array_equal(np.asarray(out.status), np.where(targeted, SUCCESS, RUNNING))


def test_manual_tree_jumps_while_approaching_a_blocked_way():
    obs = batch_obs(jax.random.key(3), 512)
    obs["enemy_close"] = jnp.ones(512, bool)
    obs["enemy_targeted"] = jnp.ones(512, bool)
    out = _tick(exp2.manual_tree2(), obs)
    far = np.asarray(obs["enemy_distance"]) >= 3.5
    blocked_n = np.asarray(obs["blocked"])[:, 0]
    jump = np.asarray(out.command["jump"])
    np.testing.assert_array_equal(jump[far], blocked_n[far])
    assert (np.asarray(out.command["forward"])[far] == 1).all()


def test_claims_compare_reuse_to_random_and_new_and_control_to_manual():
    rows = [{"configuration": n, "reward": {"max": m, "min": m, "mean": m},
             "health": {"max": 1, "min": 1, "mean": 1}, "steps": {"max": 1, "min": 1, "mean": 1},
             "training_steps": 10 if n.startswith("DQN") else 0}
            for n, m in (("DQN", 900.0), ("DQN+reuse", 800.0), ("Manual", 850.0),
                         ("Random", -200.0))]
    md = exp2.claims_markdown(rows)
    assert "DQN+reuse: 800.0 against Random -200.0 and the newly trained DQN 900.0" in md
    assert "DQN reaches Manual's mean reward (900.0 vs 850.0)" in md
    assert "| DQN | 900.0 | 1 | 1912.3 |" in md


@pytest.mark.slow
def test_run_exp2_tiny_writes_a_valid_table(tmp_path):
    rows = exp2.run_exp2(tmp_path, "tiny", progress=False)
    table = json.loads((tmp_path / "table.json").read_text())
    assert [r["configuration"] for r in table["rows"]] == [c.name for c in exp2.EXP2]
    for r in table["rows"]:
        for m in ("reward", "health", "steps"):
            assert r[m]["min"] <= r[m]["mean"] <= r[m]["max"]
    assert rows[2]["note"].startswith("policy of Experiment 1's 'DQN 8 move stop'")
    assert (tmp_path / "exp1_source" / "checkpoints" / "dqn_8_move_stop.jbt").exists()
    for f in ("table.md", "box_reward.png", "episodes.json", "curves.json"):
        assert (tmp_path / f).exists()
    # Figure 16 is drawn where a learned row has curve points (at tiny no mission may end)
    curves = json.loads((tmp_path / "curves.json").read_text())
    drawn = any(c.get("env_steps") for c in curves.values())
    assert (tmp_path / "learning_curves.png").exists() == drawn
    assert (tmp_path / "checkpoints" / "dqn__control.jbt").exists()


def test_cli_routes_exp2_and_exp3_to_their_runners(monkeypatch, tmp_path, capsys):
    from train import cli

    calls = []

    def fake(name):
        def run(out, checkpoint=None, **kw):
            calls.append((name, out, checkpoint, kw["budget"].total_steps, kw["configs"]))
            row = {"configuration": "Manual", "training_steps": 0,
                   **{m: {"max": 1.0, "min": 1.0, "mean": 1.0}
                      for m in ("reward", "health", "steps")}}
            return [row]
        return run

    from train.thesis import exp3

    monkeypatch.setattr(exp2, "run_exp2", fake("exp2"))
    monkeypatch.setattr(exp3, "run_exp3", fake("exp3"))
    from train.io.checkpoint import save_params

    policy = save_params(tmp_path / "p.jbt", {"w": np.zeros(2, np.float32)}, {})
    assert cli.main(["experiment", "exp2", "--budget", "tiny", "--out", str(tmp_path),
                     "--checkpoint", str(policy), "--only", "Manual"]) == 0
    assert cli.main(["experiment", "exp3", "--steps", "8192", "--out", str(tmp_path)]) == 0
    assert calls[0] == ("exp2", tmp_path, policy, 4096, ["Manual"])
    assert calls[1][0] == "exp3" and calls[1][3] == 8192 and calls[1][4] is None


def test_node_training_scales_table_2_and_keeps_experiment_1s_dqn_otherwise():
    training = NodeTraining(reward_scale=0.01, gradient_steps=12, exploration_fraction=0.4)
    budget = budget_of("tiny")
    learner, base = training.learner(budget), ex.dqn_algorithm(budget)
    assert learner.reward is fight_reward and learner.reward_scale == 0.01
    alg = learner.algorithm
    assert (alg.gradient_steps, alg.exploration_fraction) == (12, 0.4)
    assert alg.replace(gradient_steps=base.gradient_steps,
                       exploration_fraction=base.exploration_fraction) == base
    setup = tree_setup(exp2.control_tree(), exp2_worlds(), [exp2.CONTROL_NODE], budget,
                       training)
    assert setup.learners[exp2.CONTROL_NODE].reward_scale == 0.01
    assert EXPERIMENT1_DQN.learner(budget).reward_scale == 1.0
    with pytest.raises(ExperimentError, match="reward_scale"):
        NodeTraining(reward_scale=0.0)

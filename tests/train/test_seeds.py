"""Seeds trained together (train.nodes.seeds): the same as each seed trained alone, resumable
from one checkpoint, per-seed histories and guard names, evaluation on the same missions."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train.algos.dqn import DQNConfig
from train.algos.ppo import PPOConfig
from train.io.checkpoint import ConfigMismatchError
from train.io.run import NonFiniteError
from train.nodes import probes as tp
from train.nodes import seeds as sd
from train.nodes.evaluate import evaluate_tree, shared_evaluators
from train.nodes.learners import NodeLearner
from train.nodes.trainer import TreeConfig, TreeLearningSetup, train_tree

DQN = DQNConfig(widths=(8,), learning_rate=3e-3, batch_size=32, gradient_steps=2,
                learning_starts=32, target_update_interval=64, exploration_fraction=0.5)
PPO = PPOConfig(widths=(8,), learning_rate=1e-2, num_minibatches=2, update_epochs=1,
                anneal_lr=False)
CONFIG = TreeConfig(num_worlds=8, rollout_steps=4, total_steps=8 * 4 * 4, updates_per_call=2,
                    pool_size=8)
WORLD = tp.side_world(6)


def _setup(reward=tp.hit_reward) -> TreeLearningSetup:
    return TreeLearningSetup(
        tp.two_node_tree("A", "B"), WORLD,
        {"A": NodeLearner(DQN, reward), "B": NodeLearner(PPO, reward)}, CONFIG,
        mission_reward=tp.hit_reward)


def _leaves(tree):
    out = []
    for x in jax.tree.leaves(tree):
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            x = jax.random.key_data(x)
        out.append(np.asarray(x))
    return out


SEEDS = (3, 4)


@pytest.fixture(scope="module")
def together():
    return sd.train_seeds(_setup(), sd.seed_keys(SEEDS), progress=False)


def test_seeds_together_equal_seeds_alone(together):
    setup = _setup()
    assert together.seeds == 2
    for i, seed in enumerate(SEEDS):
        alone = train_tree(setup, jax.random.key(seed), progress=False)
        mine = together.seed_params(i)
        for a, b in zip(_leaves(mine), _leaves(alone.params), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
        h = together.histories[i]
        np.testing.assert_array_equal(h["env_steps"], alone.history["env_steps"])
        np.testing.assert_allclose(h["tree/B/loss"], alone.history["tree/B/loss"], rtol=1e-4,
                                   atol=1e-5)
        np.testing.assert_allclose(h["tree/mission/episode_return"],
                                   alone.history["tree/mission/episode_return"], rtol=1e-4)
    # the two seeds really differ (the axis is not one run copied)
    a, b = (_leaves(together.seed_params(i)["A"]) for i in (0, 1))
    assert any(not np.allclose(x, y) for x, y in zip(a, b, strict=True))


def test_one_seed_runs_the_trainers_own_program_bit_for_bit():
    """One seed skips the vmap (`SeedTrainer` runs the trainer's own update under a unit seed
    axis), so it is exactly the run `train_tree` makes from the same key."""
    setup = _setup()
    one = sd.train_seeds(setup, sd.seed_keys(SEEDS[:1]), progress=False)
    alone = train_tree(setup, jax.random.key(SEEDS[0]), progress=False)
    assert one.seeds == 1
    for a, b in zip(_leaves(one.seed_params(0)), _leaves(alone.params), strict=True):
        np.testing.assert_array_equal(a, b)
    for name, column in alone.history.items():
        np.testing.assert_array_equal(one.histories[0][name], column, err_msg=name)


def test_one_checkpoint_holds_the_seeds_and_resumes_exactly(together, tmp_path):
    setup, keys, whole = _setup(), sd.seed_keys(SEEDS), together
    first = sd.train_seeds(setup, keys, checkpoint_dir=tmp_path, log_dir=tmp_path / "log",
                           progress=False, stop_after=2)
    assert first.histories[1]["update"].tolist() == [1.0, 2.0]
    rest = sd.train_seeds(setup, keys, checkpoint_dir=tmp_path, log_dir=tmp_path / "log",
                          progress=False, resume=True)
    for a, b in zip(_leaves(whole.state), _leaves(rest.state), strict=True):
        np.testing.assert_array_equal(a, b)
    header = (tmp_path / "log" / "metrics.csv").read_text().splitlines()[0]
    assert "tree/seed1/A/loss" in header and "tree/seed0/B/loss" in header
    with pytest.raises(ConfigMismatchError, match="seeds"):
        sd.train_seeds(setup, sd.seed_keys([*SEEDS, 9]), checkpoint_dir=tmp_path,
                       progress=False, resume=True)


def test_non_finite_seed_is_named():
    def bad(obs, next_obs, node):  # NaN in every seed: the first is named
        return jnp.where(obs["t"] >= 2, jnp.nan, next_obs["hit"])

    setup = TreeLearningSetup(tp.side_tree("S"), WORLD,
                              {"S": NodeLearner(DQN.replace(learning_starts=0),
                                                bad)}, CONFIG)
    with pytest.raises(NonFiniteError, match="tree/seed0/"):
        sd.train_seeds(setup, sd.seed_keys([0, 1]), progress=False)


def test_guard_picks_the_first_bad_seed():
    trainer = sd.SeedTrainer.__new__(sd.SeedTrainer)
    guard = jnp.array([[-1, -1, 2], [-1, 1, 0]])  # (seeds, updates)
    assert trainer._seed_guard(guard, 5).tolist() == [-1, 5 + 1, 2]


def test_evaluate_seeds_matches_evaluating_each_seed(together):
    result = together
    trainer, key = result.trainer, jax.random.key(11)
    tick = jax.vmap(trainer.greedy_params)(result.params)
    together = sd.evaluate_seeds(trainer.tree, tick, WORLD, tp.hit_reward, 6, key)
    for i, ev in enumerate(together):
        alone = evaluate_tree(trainer.tree, trainer.greedy_params(result.seed_params(i)), WORLD,
                              tp.hit_reward, 6, key)
        for field in ev._fields:
            np.testing.assert_array_equal(getattr(ev, field), getattr(alone, field))
    # one program per (tree, missions), handed out again; evaluate_seeds plays it as its own
    get = shared_evaluators(WORLD, tp.hit_reward)
    assert get(trainer.tree, 6) is get(trainer.tree, 6)
    assert get(trainer.tree, 4) is not get(trainer.tree, 6)
    shared = sd.evaluate_seeds(trainer.tree, tick, WORLD, tp.hit_reward, 6, key,
                               evaluate=get(trainer.tree, 6))
    for a, b in zip(shared, together, strict=True):
        np.testing.assert_array_equal(a.reward, b.reward)
    pooled = sd.pool_evaluations(together)
    assert len(pooled.reward) == 12
    back = sd.unpool(pooled, 2)
    np.testing.assert_array_equal(back[1].reward, together[1].reward)


def test_bad_seed_input_is_refused():
    with pytest.raises(sd.SeedError, match="must differ"):
        sd.seed_keys([1, 1])
    with pytest.raises(sd.SeedError, match="typed key array"):
        sd.num_seeds(np.zeros(3))
    with pytest.raises(sd.SeedError, match="shape"):
        sd.num_seeds(jax.random.split(jax.random.key(0), (2, 2)))
    with pytest.raises(sd.SeedError, match="equal seeds"):
        sd.unpool(sd.pool_evaluations([_ev(3)]), 2)
    assert sd.seed_path("a/b.jbt", 0).name == "b.jbt"
    assert sd.seed_path("a/b.jbt", 2).name == "b.seed2.jbt"


def _ev(n):
    from train.nodes.evaluate import EvalResult

    return EvalResult(np.arange(n, dtype=float), np.zeros(n), np.ones(n, int), np.zeros(n, bool))

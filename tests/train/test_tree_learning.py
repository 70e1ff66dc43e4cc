"""Learning through the tree end to end on the side world (train.nodes.probes): two nodes in one
tree learn at once (one DQN, one PPO), masks hold during training rollouts, frozen nodes stay
bit-identical, and one node's parameters move into another tree."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbt import Condition, Sequence
from train.algos.dqn import DQNConfig
from train.algos.ppo import PPOConfig
from train.io.checkpoint import MetaMismatchError
from train.io.run import NonFiniteError
from train.nodes import probes as tp
from train.nodes.evaluate import evaluate_learned, evaluate_tree
from train.nodes.learners import NodeLearner
from train.nodes.trainer import (
    TreeConfig,
    TreeLearningSetup,
    load_node_params,
    make_tree_trainer,
    save_node_params,
    train_tree,
)

DQN = DQNConfig(widths=(16,), learning_rate=3e-3, batch_size=64, gradient_steps=4,
                learning_starts=128, target_update_interval=256, exploration_fraction=0.3)
PPO = PPOConfig(widths=(16,), learning_rate=1e-2, num_minibatches=2, update_epochs=2,
                ent_coef=0.0, anneal_lr=False)
CONFIG = TreeConfig(num_worlds=16, rollout_steps=8, total_steps=16 * 8 * 30,
                    updates_per_call=10, pool_size=16)
WORLD = tp.side_world(8)
THRESHOLD = 7.0  # mean mission reward of 8 ticks (perfect: 8, random: 0)


@pytest.fixture(scope="module")
def trained_pair():
    """A (DQN) acts where `zone` is set, B (PPO) elsewhere; both trained in one run."""
    setup = TreeLearningSetup(
        tp.two_node_tree("A", "B"), WORLD,
        {"A": NodeLearner(DQN, tp.hit_reward), "B": NodeLearner(PPO, tp.hit_reward)},
        CONFIG, mission_reward=tp.hit_reward)
    return train_tree(setup, jax.random.key(0), progress=False)


def test_two_nodes_learn_at_once_dqn_and_ppo(trained_pair):
    result = trained_pair
    ev = evaluate_learned(result.trainer, result.params, tp.hit_reward, 64, jax.random.key(1))
    assert ev.summary()["reward"]["mean"] >= THRESHOLD
    assert (ev.steps == 8).all()
    untrained = result.trainer.init_params(jax.random.key(5))
    ev0 = evaluate_learned(result.trainer, untrained, tp.hit_reward, 64, jax.random.key(1))
    assert ev0.summary()["reward"]["mean"] < THRESHOLD  # the threshold needs learning
    h = result.history
    assert len(h["update"]) == CONFIG.num_updates
    for name in ("A", "B"):
        returns = h[f"tree/{name}/episode_return"]
        assert np.isfinite(returns).any()
        assert np.isfinite(h[f"tree/{name}/loss"]).all()
        assert 0.2 < np.nanmean(h[f"tree/{name}/ticked"]) < 0.8  # each acts about half
    assert np.nanmean(h["tree/mission/episode_return"][-5:]) >= THRESHOLD - 1.0


def test_frozen_node_is_bit_identical_and_other_trains(trained_pair, tmp_path):
    """A loaded from the trained pair and frozen; B starts afresh and trains."""
    path = save_node_params(tmp_path / "a.jbt", trained_pair.trainer, "A",
                            trained_pair.params["A"])
    a_params = load_node_params(path, trained_pair.trainer, "A")
    setup = TreeLearningSetup(
        tp.two_node_tree("A", "B"), WORLD,
        {"A": NodeLearner(DQN, tp.hit_reward, frozen=True, init_params=a_params),
         "B": NodeLearner(DQN, tp.hit_reward)},
        CONFIG.replace(total_steps=16 * 8 * 10))
    trainer = make_tree_trainer(setup)
    state0 = jax.jit(trainer.init)(jax.random.key(2))
    state, _ = jax.jit(trainer.update)(state0)
    for a, b in zip(jax.tree.leaves(state.params["A"]), jax.tree.leaves(a_params), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    moved = [not np.array_equal(a, b) for a, b in zip(
        jax.tree.leaves(state.params["B"]), jax.tree.leaves(state0.params["B"]), strict=True)]
    assert any(moved)
    assert state.nodes["A"].opt_state is None and state.nodes["A"].buffer is None


def test_node_params_reused_in_another_tree(trained_pair, tmp_path):
    """The trained A, saved and loaded into a tree where the node is ticked every tick."""
    path = save_node_params(tmp_path / "a.jbt", trained_pair.trainer, "A",
                            trained_pair.params["A"])
    other = make_tree_trainer(TreeLearningSetup(
        tp.side_tree("A"), WORLD, {"A": NodeLearner(DQN, tp.hit_reward, frozen=True)},
        CONFIG))
    params = load_node_params(path, other, "A")
    ev = evaluate_tree(other.tree, other.greedy_params({"A": params}), WORLD, tp.hit_reward,
                       32, jax.random.key(3))
    assert ev.summary()["reward"]["mean"] >= THRESHOLD
    wider = make_tree_trainer(TreeLearningSetup(
        tp.side_tree("A"), WORLD, {"A": NodeLearner(DQN.replace(widths=(32,)), tp.hit_reward)},
        CONFIG))
    with pytest.raises(MetaMismatchError, match="network"):
        load_node_params(path, wider, "A")


@pytest.mark.parametrize("algorithm", [DQN.replace(exploration_fraction=1.0), PPO])
def test_masked_action_never_chosen_in_training_rollouts(algorithm):
    """`move left` is masked where `zone` is set; exploring rollouts never pick it there."""
    not_zone = Condition("not zone?", lambda obs, bb: ~obs["zone"])
    tree = Sequence([Condition("always?", lambda obs, bb: True),
                     tp.side_node("S", masks=(not_zone, None))])
    setup = TreeLearningSetup(tree, WORLD, {"S": NodeLearner(algorithm, tp.hit_reward)},
                              CONFIG.replace(total_steps=16 * 8 * 10))
    trainer = make_tree_trainer(setup)
    state = jax.jit(trainer.init)(jax.random.key(4))
    params = trainer.act_params(state.params, {"S": 1.0})  # epsilon 1 / sampling
    run = jax.jit(trainer.rollout.run)
    carry, actions, masks, valid = state.carry, [], [], []
    for k in jax.random.split(jax.random.key(5), 5):
        carry, (emitted, _) = run(params, carry, state.pool, k)
        tr = emitted["S"].transition
        actions.append(np.asarray(tr.action))
        masks.append(np.asarray(tr.mask))
        valid.append(np.asarray(emitted["S"].valid))
    action, mask, valid = (np.concatenate(x) for x in (actions, masks, valid))
    chosen_allowed = np.take_along_axis(mask, action[..., None], axis=-1)[..., 0]
    assert valid.sum() > 500
    assert chosen_allowed[valid].all()
    assert (~mask[valid][:, 0]).sum() > 100  # the mask was often active
    assert (action[valid] == 0).sum() > 50  # and left was still chosen where allowed


def test_stopped_and_resumed_run_equals_uninterrupted(tmp_path):
    setup = TreeLearningSetup(
        tp.two_node_tree("A", "B"), WORLD,
        {"A": NodeLearner(DQN, tp.hit_reward), "B": NodeLearner(PPO, tp.hit_reward)},
        CONFIG.replace(total_steps=16 * 8 * 4, updates_per_call=2))
    key = jax.random.key(9)
    whole = train_tree(setup, key, progress=False)
    first = train_tree(setup, key, checkpoint_dir=tmp_path, progress=False, stop_after=2)
    assert len(first.history["update"]) == 2
    rest = train_tree(setup, key, checkpoint_dir=tmp_path, progress=False, resume=True)
    assert rest.history["update"].tolist() == [3.0, 4.0]
    for a, b in zip(jax.tree.leaves(whole.state), jax.tree.leaves(rest.state), strict=True):
        if jax.dtypes.issubdtype(a.dtype, jax.dtypes.prng_key):
            a, b = jax.random.key_data(a), jax.random.key_data(b)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(whole.history["tree/B/loss"][2:], rest.history["tree/B/loss"])


def test_non_finite_loss_stops_training_naming_the_node(tmp_path):
    def bad_reward(obs, next_obs, node):
        return jnp.where(obs["t"] >= 3, jnp.nan, next_obs["hit"])

    setup = TreeLearningSetup(tp.side_tree("S"), WORLD,
                              {"S": NodeLearner(DQN.replace(learning_starts=0), bad_reward)},
                              CONFIG.replace(total_steps=16 * 8 * 4, updates_per_call=2))
    with pytest.raises(NonFiniteError, match="tree/S/"):
        train_tree(setup, jax.random.key(0), checkpoint_dir=tmp_path, progress=False)


@pytest.mark.parametrize("algorithm", [DQN.replace(learning_starts=0), PPO])
def test_reward_scale_learns_from_scaled_rewards(algorithm):
    """A learner with reward_scale s updates exactly as one given s times the rewards."""
    def setup(scale, reward):
        return make_tree_trainer(TreeLearningSetup(
            tp.side_tree("S"), WORLD, {"S": NodeLearner(algorithm, reward, reward_scale=scale)},
            CONFIG.replace(total_steps=16 * 8 * 10))).learners["S"]

    def scaled_hit(obs, next_obs, node):
        return 0.25 * tp.hit_reward(obs, next_obs, node)

    scaled, plain = setup(0.25, tp.hit_reward), setup(1.0, scaled_hit)
    state = scaled.init(jax.random.key(0))
    k_obs, k_act, k_rew, k_learn = jax.random.split(jax.random.key(1), 4)
    shape = (8, 16)
    example = scaled.example_transition()
    obs = jax.random.uniform(k_obs, shape + example.obs.shape)
    action = jax.random.randint(k_act, shape, 0, scaled.nvec[0])
    reward = jax.random.normal(k_rew, shape) * 100.0
    flag = jnp.zeros(shape, bool)
    mask = jnp.ones(shape + example.mask.shape, bool)
    tr = type(example)(obs, action, reward, flag, flag, obs[::-1], mask, mask)
    valid = jnp.ones(shape, bool)
    extras = {"log_prob": jnp.full(shape, -1.0), "value": jnp.zeros(shape)}
    steps = (jnp.asarray(0), jnp.asarray(16 * 8))
    a, _ = scaled.update(state, tr, valid, extras, *steps, k_learn)
    b, _ = plain.update(state, tr.replace(reward=0.25 * reward), valid, extras, *steps, k_learn)
    moved = False
    for x, y, x0 in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params),
                        jax.tree.leaves(state.params), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
        moved |= not np.allclose(np.asarray(x), np.asarray(x0))
    assert moved


def test_bad_reward_scale_is_refused():
    with pytest.raises(ValueError, match="reward_scale"):
        NodeLearner(DQN, tp.hit_reward, reward_scale=0.0)


def test_dqn_temperature_samples_the_softmax_of_q_in_reward_units():
    """With a temperature, a DQN node (reward_scale 0.5) picks action a with probability
    softmax(Q / (0.5 * T))[a]; a masked action never."""
    trainer = make_tree_trainer(TreeLearningSetup(
        tp.side_tree("S"), WORLD, {"S": NodeLearner(DQN, tp.hit_reward, reward_scale=0.5)},
        CONFIG))
    bound = trainer.learners["S"]
    net = bound.init_params(jax.random.key(3))
    obs = jnp.linspace(-1.0, 1.0, bound.obs_size)
    q = np.asarray(bound.network.apply(net, obs), np.float64)
    policy = bound.policy()
    params = bound.act_params(net, 0.0, temperature=0.02)
    n_actions = bound.nvec[0]
    mask = jnp.ones((n_actions,), bool)
    keys = jax.random.split(jax.random.key(4), 20_000)
    picks = np.asarray(jax.jit(jax.vmap(lambda k: policy(params, obs, mask, k)[0]))(keys))
    logits = q / (0.5 * 0.02)
    expected = np.exp(logits - logits.max())
    expected /= expected.sum()
    freq = np.bincount(picks, minlength=n_actions) / len(picks)
    np.testing.assert_allclose(freq, expected, atol=0.015)
    masked = mask.at[int(np.argmax(q))].set(False)
    picks = np.asarray(jax.jit(jax.vmap(lambda k: policy(params, obs, masked, k)[0]))(keys[:500]))
    assert not (picks == int(np.argmax(q))).any()
    with pytest.raises(ValueError, match="temperature"):
        make_tree_trainer(TreeLearningSetup(
            tp.side_tree("S"), WORLD, {"S": NodeLearner(PPO, tp.hit_reward)},
            CONFIG)).learners["S"].act_params(net, 1.0, temperature=1.0)


def test_untrained_nodes_names_a_node_that_never_made_a_gradient_step():
    """`untrained_nodes` reads each non-frozen node's grad_steps from the history: a node that
    ended at 0 is named with its stored transitions and learning_starts; frozen nodes and nodes
    that learned are not."""
    from types import SimpleNamespace

    from train.nodes.trainer import untrained_nodes

    def bound(frozen, starts):
        return SimpleNamespace(learner=SimpleNamespace(frozen=frozen),
                               config=SimpleNamespace(learning_starts=starts))

    trainer = SimpleNamespace(learners={"Parent": bound(False, 10_000), "Child": bound(False, 100),
                                        "Fixed": bound(True, 100)})
    history = {"tree/Parent/grad_steps": np.zeros(4), "tree/Parent/buffer_size": np.arange(4) * 9,
               "tree/Child/grad_steps": np.array([0, 0, 8, 16]),
               "tree/Fixed/grad_steps": np.zeros(4)}
    out = untrained_nodes(trainer, history)
    assert list(out) == ["Parent"]
    assert "27 transitions" in out["Parent"] and "10000" in out["Parent"]
    assert untrained_nodes(trainer, {}) == {}

"""Both algorithms learn the closed-form values of the probe environments (train.probes)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train.algos import dqn, networks, ppo, probes

GAMMA = 0.9
PPO_CONFIG = ppo.PPOConfig(
    num_envs=16, n_steps=8, num_minibatches=2, update_epochs=4, learning_rate=3e-3,
    ent_coef=0.0, clip_value=None, widths=(32, 32), total_timesteps=16 * 8 * 60,
    updates_per_call=60, gamma=GAMMA,
)
DQN_CONFIG = dqn.DQNConfig(
    num_envs=8, buffer_size=2000, learning_starts=200, learning_rate=3e-3, batch_size=64,
    target_update_interval=80, exploration_fraction=0.3, total_timesteps=8000,
    updates_per_call=100, widths=(32, 32), dueling=False, gamma=GAMMA,
)
# Truncated: reward 1 forever, V = 1 / (1 - gamma) = 2 at gamma 0.5 (1 + 0.5 + 0.75 + 0.875
# averaged = 1.41 if truncation were wrongly treated as termination).
TRUNC_GAMMA = 0.5


@functools.cache
def trained(algo: str, probe: str):
    """(trainer, final state) for one algorithm on one probe, trained once per test session."""
    module, config = (ppo, PPO_CONFIG) if algo == "ppo" else (dqn, DQN_CONFIG)
    if probe == "Truncated":
        config = config.replace(gamma=TRUNC_GAMMA)
    trainer = module.make_train(config, probes.ALL_PROBES[probe]())
    state, _ = jax.jit(trainer.train)(jax.random.key(0))
    return trainer, state


def ppo_outputs(probe, obs):
    trainer, state = trained("ppo", probe)
    logits, value = trainer.network.apply(state.params, jnp.asarray(obs, jnp.float32)[:, None])
    return np.asarray(logits), np.asarray(value)


def dqn_q(probe, obs):
    trainer, state = trained("dqn", probe)
    return np.asarray(trainer.network.apply(state.params, jnp.asarray(obs, jnp.float32)[:, None]))


VALUE_CASES = [
    ("ConstantReward", [1.0], [1.0]),
    ("ObsReward", [-1.0, 1.0], [-1.0, 1.0]),
    ("TwoStep", [-1.0, 1.0], [GAMMA, 1.0]),
    ("Truncated", [1.0], [1.0 / (1.0 - TRUNC_GAMMA)]),
]


@pytest.mark.parametrize(("probe", "obs", "want"), VALUE_CASES)
def test_ppo_learns_values(probe, obs, want):
    _, value = ppo_outputs(probe, obs)
    np.testing.assert_allclose(value, want, atol=0.1)


@pytest.mark.parametrize(("probe", "obs", "want"), VALUE_CASES)
def test_dqn_learns_values(probe, obs, want):
    np.testing.assert_allclose(dqn_q(probe, obs)[:, 0], want, atol=0.1)


def test_ppo_learns_action_dependent_reward():
    logits, value = ppo_outputs("ActionReward", [1.0])
    assert jax.nn.softmax(logits)[0, 1] > 0.95
    np.testing.assert_allclose(value, [1.0], atol=0.15)


def test_dqn_learns_action_dependent_reward():
    np.testing.assert_allclose(dqn_q("ActionReward", [1.0]), [[-1.0, 1.0]], atol=0.15)


def test_ppo_conditions_action_on_observation():
    logits, value = ppo_outputs("ObsActionReward", [-1.0, 1.0])
    probs = jax.nn.softmax(logits)
    assert probs[0, 0] > 0.95 and probs[1, 1] > 0.95
    np.testing.assert_allclose(value, [1.0, 1.0], atol=0.15)


def test_dqn_conditions_action_on_observation():
    np.testing.assert_allclose(dqn_q("ObsActionReward", [-1.0, 1.0]), [[1, -1], [-1, 1]],
                               atol=0.15)


def _masked_actions(algo, n=512):
    trainer, state = trained(algo, "MaskedReward")
    obs = jnp.ones((n, 1))
    mask = jnp.broadcast_to(jnp.array([True, True, False]), (n, 3))
    return np.asarray(trainer.act(state.params, obs, jax.random.key(3), greedy=False, mask=mask))


def test_ppo_masked_best_action_never_taken():
    logits, value = ppo_outputs("MaskedReward", [1.0])
    masked = networks.apply_mask(jnp.asarray(logits), jnp.array([True, True, False]))
    probs = jax.nn.softmax(masked)
    assert probs[0, 2] == 0.0 and probs[0, 1] > 0.95
    np.testing.assert_allclose(value, [0.5], atol=0.1)
    assert not np.any(_masked_actions("ppo") == 2)


def test_dqn_masked_best_action_never_taken():
    q = dqn_q("MaskedReward", [1.0])
    np.testing.assert_allclose(q[0, :2], [0.0, 0.5], atol=0.15)
    actions = _masked_actions("dqn")
    assert not np.any(actions == 2) and np.mean(actions == 1) > 0.9


def test_ppo_multidiscrete_heads():
    logits, value = ppo_outputs("MultiDiscreteReward", [1.0])
    p0, p1 = jax.nn.softmax(logits[0, :2]), jax.nn.softmax(logits[0, 2:])
    assert p0[1] > 0.9 and p1[2] > 0.9
    np.testing.assert_allclose(value, [1.0], atol=0.15)


def test_dqn_multidiscrete_heads():
    q = dqn_q("MultiDiscreteReward", [1.0])[0]
    assert q[:2].argmax() == 1 and q[2:].argmax() == 2
    # each branch's best Q is the full reward when the other branch is greedy too
    np.testing.assert_allclose([q[1], q[4]], [1.0, 1.0], atol=0.15)
    trainer, state = trained("dqn", "MultiDiscreteReward")
    action = trainer.act(state.params, jnp.ones((1,)), jax.random.key(0))
    assert action.shape == (2,) and tuple(np.asarray(action)) == (1, 2)

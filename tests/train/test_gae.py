"""GAE: hand-worked cases for plain, terminated and truncated steps, and a loop reference."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train.algos import ppo
from train.algos.returns import gae
from train.envs.batch import EnvBatch
from train.envs.gymnax import make_gymnax

F, T = False, True


def _gae(rewards, values, next_values, term, trunc, gamma, lam):
    arrs = [jnp.asarray(x, jnp.float32) for x in (rewards, values, next_values)]
    return gae(*arrs, jnp.asarray(term), jnp.asarray(trunc), gamma, lam)


def test_no_episode_end():
    # gamma = lam = 0.5, r = 1, V = V' = 0.5: every delta = 1 + 0.5 * 0.5 - 0.5 = 0.75.
    # A2 = 0.75; A1 = 0.75 + 0.25 * 0.75 = 0.9375; A0 = 0.75 + 0.25 * 0.9375 = 0.984375.
    adv, ret = _gae([1, 1, 1], [0.5] * 3, [0.5] * 3, [F] * 3, [F] * 3, 0.5, 0.5)
    np.testing.assert_allclose(adv, [0.984375, 0.9375, 0.75], rtol=1e-6)
    np.testing.assert_allclose(ret, np.asarray(adv) + 0.5, rtol=1e-6)


def test_termination_cuts_bootstrap_and_trace():
    # gamma 0.5, lam 1, V = [1, 2, 3], V' = [2, 9, 4], terminated at t = 1.
    # delta0 = 1 + 0.5 * 2 - 1 = 1; delta1 = 1 + 0 - 2 = -1 (no bootstrap); delta2 = 1 + 2 - 3 = 0.
    # A2 = 0; A1 = -1 (nothing flows back across the end); A0 = 1 + 0.5 * (-1) = 0.5.
    adv, ret = _gae([1, 1, 1], [1, 2, 3], [2, 9, 4], [F, T, F], [F, F, F], 0.5, 1.0)
    np.testing.assert_allclose(adv, [0.5, -1.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(ret, [1.5, 1.0, 3.0], rtol=1e-6)


def test_truncation_bootstraps_from_final_observation():
    # Same data, truncated at t = 1: delta1 = 1 + 0.5 * 9 - 2 = 3.5 bootstraps from V(final obs),
    # but still does not flow across: A2 = 0; A1 = 3.5; A0 = 1 + 0.5 * 3.5 = 2.75.
    adv, _ = _gae([1, 1, 1], [1, 2, 3], [2, 9, 4], [F, F, F], [F, T, F], 0.5, 1.0)
    np.testing.assert_allclose(adv, [2.75, 3.5, 0.0], rtol=1e-6)


def test_terminated_and_truncated_together_is_a_termination():
    adv, _ = _gae([1, 1, 1], [1, 2, 3], [2, 9, 4], [F, T, F], [F, T, F], 0.5, 1.0)
    np.testing.assert_allclose(adv, [0.5, -1.0, 0.0], rtol=1e-6)


def _reference(r, v, nv, term, trunc, gamma, lam):
    adv = np.zeros_like(r)
    nxt = np.zeros_like(r[0])
    for t in reversed(range(len(r))):
        delta = r[t] + gamma * (1 - term[t]) * nv[t] - v[t]
        nxt = delta + gamma * lam * (1 - np.maximum(term[t], trunc[t])) * nxt
        adv[t] = nxt
    return adv


@pytest.mark.parametrize("seed", [0, 1])
def test_matches_loop_reference_on_random_batches(seed):
    rng = np.random.default_rng(seed)
    shape = (17, 5)
    r, v, nv = (rng.normal(size=shape).astype(np.float32) for _ in range(3))
    term = rng.random(shape) < 0.15
    trunc = rng.random(shape) < 0.15
    run = jax.jit(gae, static_argnames=("gamma", "lam"))
    adv, ret = run(r, v, nv, term, trunc, gamma=0.97, lam=0.9)
    want = _reference(r, v, nv, term.astype(np.float32), trunc.astype(np.float32), 0.97, 0.9)
    np.testing.assert_allclose(adv, want, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, want + v, rtol=1e-5, atol=1e-5)



@pytest.mark.parametrize("max_steps", [500, 7])
def test_contiguous_next_values_equal_the_full_critic_pass(max_steps):
    # A real CartPole rollout: next_obs[t] == obs[t + 1] except where an episode ended. The
    # shortcut (rollout values shifted by one, critic on the last and truncated next_obs) must
    # give the full critic pass's values wherever GAE reads them (all but terminated steps).
    env, env_params = make_gymnax("CartPole-v1")
    env_params = env_params.replace(max_steps_in_episode=max_steps)
    config = ppo.PPOConfig(num_envs=3, n_steps=20, total_timesteps=60)
    trainer = ppo.make_train(config, env, env_params)
    state = trainer.init(jax.random.key(0))
    envs = EnvBatch(env, config.num_envs, env_params)
    network = trainer.network

    def step(batch, key):
        action, extras = ppo.policy_step(network, envs.action_spec, state.params, batch.obs,
                                         batch.mask, key)
        batch, tr, _ = envs.step(jax.random.fold_in(key, 1), batch, action)
        return batch, (tr, extras["log_prob"], extras["value"])

    _, (tr, logp, value) = jax.lax.scan(step, state.env, jax.random.split(jax.random.key(1), 20))
    assert bool(tr.truncated.any()) == (max_steps < 20)
    rollout = ppo.Rollout(tr, logp, value)
    full = ppo._next_values(network, state.params, rollout, contiguous=False)
    fast = ppo._next_values(network, state.params, rollout, contiguous=True)
    used = ~np.asarray(tr.terminated)
    np.testing.assert_allclose(np.asarray(fast)[used], np.asarray(full)[used], rtol=1e-5,
                               atol=1e-6)

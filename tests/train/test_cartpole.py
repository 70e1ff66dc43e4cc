"""Trainer API on gymnax CartPole-v1: both algorithms solve it within a fixed budget; chunked
and whole runs agree bit for bit; vmapped seeds are independent; bad configs are refused."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train.algos import dqn, ppo
from train.envs.gymnax import make_gymnax

ENV, ENV_PARAMS = make_gymnax("CartPole-v1")
SOLVED = 475.0
LEARNED = 300.0  # far above a uniform policy's 22 and an untrained greedy one's 9
PPO_SEEDS = (0, 1, 2)
DQN_SEEDS = (0, 1, 2, 3, 4)
SMALL = {
    "ppo": (ppo, ppo.PPOConfig(num_envs=4, n_steps=16, num_minibatches=2, update_epochs=2,
                               total_timesteps=4 * 16 * 6, updates_per_call=2)),
    "dqn": (dqn, dqn.DQNConfig(num_envs=4, learning_starts=40, buffer_size=512, batch_size=16,
                               target_update_interval=40, total_timesteps=4 * 60,
                               updates_per_call=20)),
}


def _solve(module, config, seeds):
    """Train the seeds vmapped in one jit; 100 greedy episodes of each seed's last params."""
    trainer = module.make_train(config, ENV, ENV_PARAMS)
    keys = jnp.stack([jax.random.key(s) for s in seeds])
    state, metrics = jax.jit(jax.vmap(trainer.train))(keys)
    evaluate = jax.jit(jax.vmap(lambda p: trainer.evaluate(p, jax.random.key(10_000), 100)))
    return trainer, state, metrics, np.asarray(evaluate(state.params))


def test_ppo_solves_cartpole_on_most_seeds_and_learns_on_every_seed():
    # Which seed falls short moves with the CPU: float rounding parts the trajectories (all
    # three reached 475 where this was written; on an AVX-512 machine key 0 ended at 397).
    config = ppo.PPOConfig.cartpole()
    _, state, metrics, returns = _solve(ppo, config, PPO_SEEDS)
    assert returns.shape == (len(PPO_SEEDS), 100)
    means = returns.mean(axis=1)
    assert (means >= SOLVED).sum() >= 2 and (means >= LEARNED).all(), means
    assert (np.asarray(state.env_steps) == config.num_updates * config.batch_size).all()
    assert metrics["episode_return"].shape == (len(PPO_SEEDS), config.num_updates)


def test_dqn_solves_cartpole_on_one_of_two_seeds_and_learns_on_both():
    # Keys 0 and 1. The preset is seed-sensitive: of keys 0-9, six reach 475 and 2 and 9 end
    # near it (443, 453), 3 and 4 short (125, 208); see the slow test below. Which keys fall
    # short moves with the random stream and with the CPU (key 1: 475 where this was written,
    # 445 on an AVX-512 machine).
    config = dqn.DQNConfig.cartpole()
    _, state, _, returns = _solve(dqn, config, DQN_SEEDS[:2])
    means = returns.mean(axis=1)
    assert (means >= SOLVED).any() and (means >= LEARNED).all(), means
    assert (np.asarray(state.grad_steps) > 0).all()


@pytest.mark.slow
def test_dqn_solves_cartpole_for_most_seeds():
    seeds = tuple(range(10))
    _, _, _, returns = _solve(dqn, dqn.DQNConfig.cartpole(), seeds)
    assert (returns.mean(axis=1) >= SOLVED).sum() >= 6, returns.mean(axis=1)


def test_dqn_acts_uniformly_until_learning_starts():
    # SB3 fills its buffer with uniform random actions before learning; Stable-Baselines 2 (the
    # thesis's preset) follows the epsilon schedule from the first step.
    config = dqn.DQNConfig(total_timesteps=10_000, learning_starts=2_000, exploration_fraction=0.5)
    steps = jnp.array([0, 1_999, 2_000, 5_000])
    np.testing.assert_allclose(dqn.behaviour_epsilon(config, steps),
                               [1.0, 1.0, 1.0 - 0.98 * 0.4, 0.02], rtol=1e-6)
    sb2 = dqn.DQNConfig.stable_baselines(total_timesteps=10_000, learning_starts=2_000)
    np.testing.assert_allclose(dqn.behaviour_epsilon(sb2, steps),
                               dqn.epsilon_at(sb2, steps), rtol=1e-6)
    assert float(dqn.behaviour_epsilon(sb2, jnp.array(1_500))) < 1.0


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_chunked_updates_equal_the_whole_run_bit_for_bit(algo):
    module, config = SMALL[algo]
    trainer = module.make_train(config, ENV, ENV_PARAMS)
    key = jax.random.key(7)
    whole, whole_metrics = jax.jit(trainer.train)(key)
    state = jax.jit(trainer.init)(key)
    update = jax.jit(trainer.update)
    chunks = []
    for _ in range(trainer.num_updates // config.updates_per_call):
        state, m = update(state)
        chunks.append(m)
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(whole), strict=True):
        if jnp.issubdtype(a.dtype, jax.dtypes.prng_key):
            a, b = jax.random.key_data(a), jax.random.key_data(b)
        np.testing.assert_array_equal(a, b)
    joined = jax.tree.map(lambda *xs: np.concatenate(xs), *chunks)
    for name in ("loss", "episode_return", "env_steps"):
        np.testing.assert_array_equal(joined[name], whole_metrics[name])


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_vmapped_seeds_are_independent_and_match_single_runs(algo):
    module, config = SMALL[algo]
    trainer = module.make_train(config, ENV, ENV_PARAMS)
    keys = jax.random.split(jax.random.key(1), 2)
    inits = jax.vmap(trainer.init)(keys)
    kernels = [x for x in jax.tree.leaves(inits.params) if x.ndim == 3]
    assert all(not np.allclose(k[0], k[1]) for k in kernels)  # no shared init key
    states, _ = jax.jit(jax.vmap(trainer.train))(keys)
    single, _ = jax.jit(trainer.train)(keys[1])
    for a, b in zip(jax.tree.leaves(states.params), jax.tree.leaves(single.params), strict=True):
        np.testing.assert_allclose(a[1], b, rtol=1e-4, atol=1e-5)
    assert not np.allclose(np.asarray(states.env.obs[0]), np.asarray(states.env.obs[1]))


def test_act_and_evaluate_are_greedy_and_deterministic():
    module, config = SMALL["ppo"]
    trainer = module.make_train(config, ENV, ENV_PARAMS)
    state = trainer.init(jax.random.key(0))
    obs = jax.random.normal(jax.random.key(1), (6, 4))
    a1 = trainer.act(state.params, obs, jax.random.key(2))
    a2 = trainer.act(state.params, obs, jax.random.key(3))
    np.testing.assert_array_equal(a1, a2)  # greedy ignores the key
    r1 = trainer.evaluate(state.params, jax.random.key(4), 5)
    r2 = trainer.evaluate(state.params, jax.random.key(4), 5)
    np.testing.assert_array_equal(r1, r2)


def test_bad_configs_name_the_field():
    with pytest.raises(ValueError, match="num_minibatches"):
        ppo.PPOConfig(num_envs=3, n_steps=5, num_minibatches=4)
    with pytest.raises(ValueError, match="updates_per_call"):
        ppo.PPOConfig(num_envs=4, n_steps=16, total_timesteps=64 * 3, updates_per_call=2)
    with pytest.raises(ValueError, match="tau"):
        dqn.DQNConfig(tau=0.0)
    with pytest.raises(ValueError, match="total_timesteps"):
        dqn.DQNConfig(total_timesteps=3, num_envs=4)


def test_presets_carry_the_stable_baselines_defaults():
    p = ppo.PPOConfig.stable_baselines()
    assert (p.n_steps, p.num_minibatches, p.update_epochs, p.learning_rate, p.ent_coef,
            p.vf_coef, p.clip_eps, p.gamma, p.gae_lambda, p.max_grad_norm) == (
        128, 4, 4, 2.5e-4, 0.01, 0.5, 0.2, 0.99, 0.95, 0.5)
    d = dqn.DQNConfig.stable_baselines()
    assert (d.learning_rate, d.buffer_size, d.exploration_fraction, d.exploration_final_eps,
            d.train_freq, d.batch_size, d.learning_starts, d.target_update_interval, d.gamma,
            d.double_q, d.dueling) == (5e-4, 50_000, 0.1, 0.02, 1, 32, 1000, 500, 0.99, True, True)

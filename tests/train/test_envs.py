"""The gymnax adapter and the auto-resetting env batch."""

import gymnax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims.noise import tick_uniform
from train.algos.probes import Truncated
from train.envs.batch import EnvBatch, evaluate_policy
from train.envs.gymnax import GymnaxEnv, make_gymnax
from train.envs.typed import TypedWorlds
from train.envs.worlds import SimWorlds


def test_gymnax_adapter_matches_gymnax_step_and_splits_truncation():
    raw, params = gymnax.make("CartPole-v1")
    params = params.replace(max_steps_in_episode=5)
    env = GymnaxEnv(raw)
    obs, state = env.reset(jax.random.key(0), params)
    raw_state = state
    for t in range(5):
        key = jax.random.key(t + 1)
        obs, state, reward, term, trunc, _ = env.step(key, state, t % 2, params)
        raw_obs, raw_state, raw_reward, raw_term, raw_trunc, _ = raw.step(
            key, raw_state, t % 2, params)
        assert not term  # alternating pushes keep the pole up for 5 steps
        assert bool(trunc) == (t == 4) == bool(raw_trunc)
        if t < 4:  # gymnax auto-resets on the last step; before that the two agree exactly
            np.testing.assert_allclose(obs, raw_obs, rtol=1e-5, atol=1e-7)
        assert float(reward) == float(raw_reward) == 1.0


def test_gymnax_adapter_reports_termination_not_truncation():
    env, params = make_gymnax("CartPole-v1")
    _, state = env.reset(jax.random.key(0), params)
    for t in range(200):
        _, state, _, term, trunc, _ = env.step(jax.random.key(t), state, 1, params)
        if term:
            break
    assert term and not trunc and t < 100


def test_batch_resets_only_finished_worlds_and_keeps_final_obs():
    env, params = make_gymnax("CartPole-v1")
    batch_env = EnvBatch(env, 4, params)
    batch = batch_env.reset(jax.random.key(0))
    step = jax.jit(batch_env.step)
    actions = jnp.array([1, 1, 0, 0])  # constant pushes: worlds fall at their own times
    ended = np.zeros(4, bool)
    for t in range(60):
        key = jax.random.key(100 + t)
        before = batch
        batch, tr, stats = step(key, batch, actions)
        # the transition's next_obs is the un-reset step of each world
        direct = jax.vmap(lambda k, s, a: env.step(k, s, a, params)[0])(
            jax.random.split(jax.random.split(key)[0], 4), before.env_state, actions)
        np.testing.assert_allclose(tr.next_obs, direct, rtol=1e-5, atol=1e-7)
        done = np.asarray(stats["done"])
        time = np.asarray(batch.env_state.time)
        np.testing.assert_array_equal(time[done], 0)
        np.testing.assert_array_equal(time[~done], np.asarray(before.env_state.time)[~done] + 1)
        np.testing.assert_array_equal(np.asarray(batch.obs)[~done], np.asarray(tr.next_obs)[~done])
        np.testing.assert_array_equal(np.asarray(stats["episode_length"])[done],
                                      np.asarray(before.episode_length)[done] + 1)
        ended |= done
    assert ended.all()


@pytest.mark.parametrize("max_resets", [None, 1, 2])
def test_chunked_resets_reset_every_finished_world(max_resets):
    batch_env = EnvBatch(Truncated(), 5, None, max_resets_per_step=max_resets)
    batch = batch_env.reset(jax.random.key(0))
    step = jax.jit(batch_env.step)
    for t in range(Truncated.limit):
        batch, tr, stats = step(jax.random.key(t), batch, jnp.zeros(5, jnp.int32))
    assert np.all(stats["done"]) and np.all(tr.truncated) and not np.any(tr.terminated)
    np.testing.assert_array_equal(stats["episode_return"], [4.0] * 5)
    np.testing.assert_array_equal(batch.env_state.t, [0] * 5)
    np.testing.assert_array_equal(batch.episode_return, [0.0] * 5)


def test_evaluate_policy_counts_each_episode_once():
    returns = jax.jit(
        lambda k: evaluate_policy(k, Truncated(), None, lambda o, m: jnp.zeros(7, jnp.int32), 7)
    )(jax.random.key(0))
    np.testing.assert_array_equal(returns, [float(Truncated.limit)] * 7)


def test_bad_spaces_are_refused_by_name():
    class BoxActions(Truncated):
        def action_space(self, params=None):
            import gymnasium
            return gymnasium.spaces.Box(-1, 1, (2,))

    with pytest.raises(TypeError, match="action_space"):
        EnvBatch(BoxActions(), 2)
    with pytest.raises(ValueError, match="n_envs"):
        EnvBatch(Truncated(), 0)


@pytest.mark.parametrize("typed", [False, True])
def test_missions_drawn_from_one_pool_world_draw_different_noise(typed):
    # A pool world carries the key it was generated with, and the step draws its mobs' and
    # arrows' noise as tick_uniform(world.key, world.tick): two missions started from the same
    # pool world differ only if each drawn world gets a key of its own.
    env = TypedWorlds(scenario="mob_rotation") if typed else SimWorlds()
    made = env.make_pool(jax.random.key(0), 3)  # one world generation compiled, not two
    obs, worlds = made.obs, made.state
    pool = jax.tree.map(lambda a: a[:1], made)  # a pool of one world
    before = np.asarray(jax.random.key_data(worlds.key))
    done = jnp.array([True, True, False])
    obs, worlds = jax.jit(env.reset_done)(jax.random.key(2), pool, obs, worlds, done)
    same_start = jax.tree.map(lambda a: np.asarray(a[0] == a[1]).all(), worlds.mobs)
    assert all(jax.tree.leaves(same_start))  # both are pool world 0
    keys = np.asarray(jax.random.key_data(worlds.key))
    np.testing.assert_array_equal(keys[2], before[2])  # an unfinished world keeps its key
    noise = [np.asarray(jax.vmap(lambda k, t=t: tick_uniform(k, jnp.int32(t), 4))(worlds.key))
             for t in range(3)]
    assert all(not np.allclose(u[0], u[1]) for u in noise)

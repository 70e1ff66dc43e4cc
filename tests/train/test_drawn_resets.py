"""EnvBatch.draw_resets: a rollout's fresh starts drawn before it are the env's own resets, one
per world and step, and a world that finishes takes exactly its step's one."""

import jax
import jax.numpy as jnp
import numpy as np

from train.algos.probes import Truncated
from train.envs.batch import EnvBatch
from train.envs.gymnax import make_gymnax


def test_drawn_resets_are_the_envs_resets_one_per_world_and_step():
    env, params = make_gymnax("CartPole-v1")
    envs = EnvBatch(env, 3, params)
    key = jax.random.key(4)
    obs, state, mask = envs.draw_resets(key, 5)
    assert obs.shape == (5, 3, 4) and mask.shape == (5, 3, 2)
    keys = jax.random.split(key, (5, 3))
    for t in range(5):
        for i in range(3):
            want, _ = env.reset(keys[t, i], params)
            np.testing.assert_array_equal(obs[t, i], want)
    assert len(np.unique(np.asarray(obs).reshape(-1, 4), axis=0)) == 15  # all distinct


def test_finished_worlds_take_their_steps_drawn_start():
    env, params = make_gymnax("CartPole-v1")
    envs = EnvBatch(env, 4, params)
    batch = envs.reset(jax.random.key(0))
    steps = 40
    resets = envs.draw_resets(jax.random.key(1), steps)
    step = jax.jit(envs.step)
    ended = np.zeros(4, bool)
    for t in range(steps):
        slice_t = jax.tree.map(lambda x, t=t: x[t], resets)
        batch, tr, stats = step(jax.random.key(t), batch, jnp.ones(4, jnp.int32), slice_t)
        done = np.asarray(stats["done"])
        np.testing.assert_array_equal(np.asarray(batch.obs)[done], np.asarray(slice_t[0])[done])
        np.testing.assert_array_equal(np.asarray(batch.obs)[~done],
                                      np.asarray(tr.next_obs)[~done])
        ended |= done
    assert ended.all()  # pushing right always topples the pole well within 40 steps


def test_worlds_reset_as_they_finish_draw_nothing_before():
    assert EnvBatch(Truncated(), 5, None, max_resets_per_step=2).draw_resets(
        jax.random.key(0), 3) is None

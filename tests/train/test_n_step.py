"""n-step transitions (`train.algos.returns.n_step_transitions`): a hand-worked case, a loop
reference over random episode ends and validity, and DQN learning the probes' values with them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train.algos import dqn, probes
from train.algos.returns import n_step_transitions
from train.core import Transition
from train.nodes.learners import NodeLearner, NodeLearnerError

F, T = False, True


def _transitions(reward, term, trunc, next_obs, discount=None):
    reward = jnp.asarray(reward, jnp.float32)
    shape = reward.shape
    nxt = jnp.asarray(next_obs, jnp.float32).reshape(shape + (1,))
    mask = jnp.ones(shape + (2,), bool)
    return Transition(obs=jnp.zeros_like(nxt), action=jnp.zeros(shape, jnp.int32), reward=reward,
                      terminated=jnp.asarray(term), truncated=jnp.asarray(trunc), next_obs=nxt,
                      mask=mask, next_mask=mask,
                      discount=None if discount is None else jnp.asarray(discount, jnp.float32))


def test_hand_worked_three_step():
    # gamma 0.5, n 3, rewards 1, 2, 4, 8, terminated at t = 2:
    # t0: 1 + 0.5 * 2 + 0.25 * 4 = 3, discount 0.125, ends terminated at s'_2
    # t1: 2 + 0.5 * 4 = 4 (t2 ended the episode), discount 0.25, terminated
    # t2: 4, discount 0.5, terminated; t3: 8 alone (the chunk ends), discount 0.5
    tr = _transitions([1, 2, 4, 8], [F, F, T, F], [F] * 4, [10, 11, 12, 13])
    out = n_step_transitions(tr, None, 0.5, 3)
    np.testing.assert_allclose(out.reward, [3, 4, 4, 8])
    np.testing.assert_allclose(out.discount, [0.125, 0.25, 0.5, 0.5])
    np.testing.assert_array_equal(out.terminated, [T, T, T, F])
    np.testing.assert_allclose(out.next_obs[:, 0], [12, 12, 12, 13])


def test_truncation_stops_the_fold_and_keeps_its_bootstrap():
    tr = _transitions([1, 1, 1], [F, F, F], [F, T, F], [5, 6, 7])
    out = n_step_transitions(tr, None, 0.5, 3)
    np.testing.assert_allclose(out.reward, [1.5, 1, 1])
    np.testing.assert_array_equal(out.truncated, [T, T, F])
    np.testing.assert_array_equal(out.terminated, [F, F, F])
    np.testing.assert_allclose(out.next_obs[:, 0], [6, 6, 7])


def test_n_one_is_the_one_step_transition():
    tr = _transitions([1, 2], [F, T], [F, F], [3, 4])
    out = n_step_transitions(tr, None, 0.9, 1)
    np.testing.assert_allclose(out.reward, [1, 2])
    np.testing.assert_allclose(out.discount, [0.9, 0.9])
    with pytest.raises(ValueError, match="n >= 1"):
        n_step_transitions(tr, None, 0.9, 0)


def _reference(r, term, trunc, nxt, valid, disc, n):
    t_len, worlds = r.shape
    out_r, out_d = np.zeros_like(r), np.zeros_like(r)
    out_term, out_trunc = np.zeros_like(term), np.zeros_like(trunc)
    out_next = np.zeros_like(nxt)
    for w in range(worlds):
        for t in range(t_len):
            ret, d, k = 0.0, 1.0, t
            for j in range(n):
                k = t + j
                if j > 0 and (k >= t_len or not valid[k, w] or term[k - 1, w] or trunc[k - 1, w]):
                    k -= 1
                    break
                ret += d * r[k, w]
                d *= disc[k, w]
            out_r[t, w], out_d[t, w] = ret, d
            out_term[t, w], out_trunc[t, w], out_next[t, w] = term[k, w], trunc[k, w], nxt[k, w]
    return out_r, out_d, out_term, out_trunc, out_next


@pytest.mark.parametrize("n", [2, 3, 5])
@pytest.mark.parametrize("own_discount", [False, True])
def test_matches_a_loop_reference(n, own_discount):
    rng = np.random.default_rng(n)
    shape = (9, 6)
    r = rng.normal(size=shape).astype(np.float32)
    term, trunc = rng.random(shape) < 0.15, rng.random(shape) < 0.1
    valid = rng.random(shape) < 0.8
    nxt = rng.normal(size=shape).astype(np.float32)
    disc = (rng.uniform(0.5, 1.0, shape) if own_discount else np.full(shape, 0.9)).astype(
        np.float32)
    tr = _transitions(r, term, trunc, nxt, disc if own_discount else None)
    out = n_step_transitions(tr, jnp.asarray(valid), 0.9, n)
    want = _reference(r, term, trunc, nxt, valid, disc, n)
    np.testing.assert_allclose(out.reward, want[0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(out.discount, want[1], rtol=1e-5)
    np.testing.assert_array_equal(out.terminated, want[2])
    np.testing.assert_array_equal(out.truncated, want[3])
    np.testing.assert_allclose(out.next_obs[..., 0], want[4])


GAMMA = 0.9
CONFIG = dqn.DQNConfig(
    num_envs=8, buffer_size=2000, learning_starts=200, learning_rate=3e-3, batch_size=64,
    target_update_interval=80, exploration_fraction=0.3, total_timesteps=8000, train_freq=4,
    gradient_steps=4, updates_per_call=50, widths=(32, 32), dueling=False, gamma=GAMMA, n_step=3)


@pytest.mark.parametrize(("probe", "obs", "want", "gamma"), [
    ("TwoStep", [-1.0, 1.0], [GAMMA, 1.0], GAMMA),
    ("Truncated", [1.0], [2.0], 0.5),  # reward 1 forever: 1 / (1 - gamma) only if it bootstraps
])
def test_dqn_with_n_step_learns_the_probe_values(probe, obs, want, gamma):
    trainer = dqn.make_train(CONFIG.replace(gamma=gamma), probes.ALL_PROBES[probe]())
    state, _ = jax.jit(trainer.train)(jax.random.key(0))
    q = trainer.network.apply(state.params, jnp.asarray(obs, jnp.float32)[:, None])
    np.testing.assert_allclose(np.asarray(q)[:, 0], want, atol=0.1)


def test_bad_n_step_is_refused():
    with pytest.raises(ValueError, match="n_step"):
        dqn.DQNConfig(n_step=0)
    with pytest.raises(NodeLearnerError, match="n_step"):
        NodeLearner(dqn.DQNConfig(n_step=3), reward=lambda o, n, t: 0.0, credit="option")

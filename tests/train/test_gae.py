"""GAE: hand-worked cases for plain, terminated and truncated steps, and a loop reference."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train.returns import gae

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

"""Networks and categorical heads: widths, dueling, shared torso, masks, MultiDiscrete."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train.algos import networks
from train.core import ActionSpec

DISCRETE = ActionSpec(nvec=(3,), scalar=True)
MULTI = ActionSpec(nvec=(2, 3), scalar=False)


def _torso_kernel_shapes(params):
    torso = params["params"]["MLP_0"]
    return [torso[f"Dense_{i}"]["kernel"].shape for i in range(len(torso))]


@pytest.mark.parametrize("widths", [(64, 64), (128, 64, 32), (32, 16)])
def test_mlp_widths(widths):
    net = networks.QNetwork(nvec=(4,), widths=widths)
    params = net.init(jax.random.key(0), jnp.zeros((5,)))
    sizes = (5, *widths)
    assert _torso_kernel_shapes(params) == list(zip(sizes[:-1], sizes[1:], strict=True))
    assert params["params"]["Dense_0"]["kernel"].shape == (widths[-1], 4)
    assert net.apply(params, jnp.zeros((7, 5))).shape == (7, 4)


def test_dueling_q_is_value_plus_centred_advantage():
    net = networks.QNetwork(nvec=(2, 3), widths=(8,), dueling=True)
    params = net.init(jax.random.key(0), jnp.zeros((3,)))
    obs = jax.random.normal(jax.random.key(1), (4, 3))
    q, inter = net.apply(params, obs, capture_intermediates=True)
    # Dense_0 is the advantage head (5 outputs), Dense_1 the value head (one per sub-action)
    adv = inter["intermediates"]["Dense_0"]["__call__"][0]
    value = inter["intermediates"]["Dense_1"]["__call__"][0]
    want = jnp.concatenate([value[:, :1] + adv[:, :2] - adv[:, :2].mean(-1, keepdims=True),
                            value[:, 1:] + adv[:, 2:] - adv[:, 2:].mean(-1, keepdims=True)], -1)
    np.testing.assert_allclose(q, want, rtol=1e-5, atol=1e-6)


def test_actor_critic_shared_torso_has_one_torso():
    def n_params(shared):
        net = networks.ActorCritic(nvec=(3,), widths=(16, 16), shared_torso=shared)
        params = net.init(jax.random.key(0), jnp.zeros((4,)))
        return sum(x.size for x in jax.tree.leaves(params))

    torso = (4 * 16 + 16) + (16 * 16 + 16)
    assert n_params(False) - n_params(True) == torso


def test_masked_action_never_sampled_and_has_zero_probability():
    logits = jnp.array([5.0, 0.0, -1.0])
    mask = jnp.array([False, True, True])
    masked = networks.apply_mask(logits, mask)
    actions = networks.sample_action(jax.random.key(0), DISCRETE,
                                     jnp.broadcast_to(masked, (4000, 3)))
    assert not np.any(np.asarray(actions) == 0)
    assert jax.nn.softmax(masked)[0] == 0.0
    assert networks.greedy_action(DISCRETE, masked) == 1


def test_masked_entropy_is_finite_with_finite_gradient():
    mask = jnp.array([True, True, False])
    # uniform over the two allowed actions: entropy ln 2
    np.testing.assert_allclose(networks.entropy(DISCRETE, networks.apply_mask(jnp.zeros(3), mask)),
                               np.log(2.0), rtol=1e-6)
    grad = jax.grad(lambda x: networks.entropy(DISCRETE, networks.apply_mask(x, mask)))(
        jnp.array([1.0, -2.0, 3.0]))
    assert np.all(np.isfinite(grad)) and grad[2] == 0.0


def test_multidiscrete_log_prob_and_entropy_sum_over_branches():
    logits = jnp.array([0.3, -0.2, 1.0, 0.0, -1.0])
    action = jnp.array([1, 0])
    lp0 = jax.nn.log_softmax(logits[:2])
    lp1 = jax.nn.log_softmax(logits[2:])
    np.testing.assert_allclose(networks.log_prob(MULTI, logits, action), lp0[1] + lp1[0],
                               rtol=1e-6)
    ent = -(jnp.exp(lp0) * lp0).sum() - (jnp.exp(lp1) * lp1).sum()
    np.testing.assert_allclose(networks.entropy(MULTI, logits), ent, rtol=1e-6)
    sample = networks.sample_action(jax.random.key(0), MULTI, jnp.broadcast_to(logits, (9, 5)))
    assert sample.shape == (9, 2)
    assert np.all((sample[:, 0] < 2) & (sample[:, 1] < 3))
    np.testing.assert_array_equal(networks.greedy_action(MULTI, logits), [0, 0])


def test_multidiscrete_sampling_frequencies_match_softmax():
    logits = jnp.array([0.0, 1.0, 0.5, -0.5, 0.0])
    sample = networks.sample_action(jax.random.key(4), MULTI, jnp.broadcast_to(logits, (20000, 5)))
    freq1 = np.bincount(np.asarray(sample[:, 1]), minlength=3) / 20000
    np.testing.assert_allclose(freq1, jax.nn.softmax(logits[2:]), atol=0.015)


def test_random_action_respects_mask_per_branch():
    mask = jnp.array([True, False, False, True, True])
    a = networks.random_action(jax.random.key(0), MULTI, mask, (500,))
    assert np.all(np.asarray(a[:, 0]) == 0) and not np.any(np.asarray(a[:, 1]) == 0)


def test_jit_and_vmap_match_single_calls():
    net = networks.ActorCritic(nvec=(3,), widths=(8,))
    params = net.init(jax.random.key(0), jnp.zeros((2,)))
    obs = jax.random.normal(jax.random.key(1), (5, 2))
    batched = jax.jit(net.apply)(params, obs)
    single = [net.apply(params, o) for o in obs]
    np.testing.assert_allclose(batched[0], np.stack([s[0] for s in single]), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(batched[1], np.stack([s[1] for s in single]), rtol=1e-5, atol=1e-6)


def test_orthogonal_init_equals_flax_plain_and_vmapped_with_one_qr_per_matrix():
    # The vmapped QR runs matrix by matrix (jaxlib's batched CPU QR can deadlock in its pool).
    import flax.linen as nn

    from train.algos.networks import _orthogonal

    keys = jax.random.split(jax.random.key(3), 3)
    for scale, shape in ((np.sqrt(2.0), (4, 64)), (0.01, (64, 2)), (1.0, (9, 5))):
        ours, flax_init = _orthogonal(scale), nn.initializers.orthogonal(scale)
        np.testing.assert_array_equal(ours(keys[0], shape), flax_init(keys[0], shape))
        batched = jax.jit(jax.vmap(lambda k, f=ours, s=shape: f(k, s)))
        reference = jax.vmap(lambda k, f=flax_init, s=shape: f(k, s))(keys)
        np.testing.assert_array_equal(batched(keys), reference)
        hlo = batched.lower(keys).as_text()
        assert "while" in hlo and "lapack_sgeqrf" in hlo

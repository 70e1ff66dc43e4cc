"""networks.init_batched: a module's init with its kernels' random draws (orthogonal and
lecun_normal) made in one vectorised call per kind gives exactly flax's own init (plain, jitted
and vmapped over seeds), for the actor-critic and the Q-networks."""

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train.algos import networks


def _equal(a, b) -> None:
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("nvec, widths, shared", [((2,), (64, 64), False),
                                                  ((3, 4), (16, 8, 5), False),
                                                  ((5,), (6, 6), True)])
def test_init_batched_is_flax_init_value_for_value(nvec, widths, shared):
    net = networks.ActorCritic(nvec=nvec, widths=widths, shared_torso=shared)
    obs = jnp.zeros((7,))
    key = jax.random.key(11)
    _equal(networks.init_batched(net, key, obs), net.init(key, obs))


@pytest.mark.parametrize("nvec, widths, dueling", [((2,), (64, 64), False),
                                                   ((3, 4), (16, 8, 5), True)])
def test_init_batched_q_network_is_flax_init_value_for_value(nvec, widths, dueling):
    net = networks.QNetwork(nvec=nvec, widths=widths, dueling=dueling)
    obs = jnp.zeros((7,))
    key = jax.random.key(5)
    _equal(networks.init_batched(net, key, obs), net.init(key, obs))
    # the direct path is flax's default Dense kernel init itself (the fixture of
    # test_redesign_behaviour holds DQN parameters drawn before init_batched existed)
    assert networks._lecun_normal()(key, (7, 3)).tolist() == \
        nn.linear.default_kernel_init(key, (7, 3)).tolist()


@pytest.mark.parametrize("net", [networks.ActorCritic(nvec=(2,), widths=(16, 16)),
                                 networks.QNetwork(nvec=(2,), widths=(16, 16), dueling=True)])
def test_init_batched_jitted_and_vmapped_over_seeds(net):
    obs = jnp.zeros((4,))
    keys = jax.random.split(jax.random.key(2), 3)
    _equal(jax.jit(jax.vmap(lambda k: networks.init_batched(net, k, obs)))(keys),
           jax.vmap(lambda k: net.init(k, obs))(keys))


@pytest.mark.parametrize("net", [networks.ActorCritic(nvec=(2,), widths=(32, 32)),
                                 networks.QNetwork(nvec=(2,), widths=(32, 32), dueling=True)])
def test_init_batched_draws_once(net):
    key = jax.random.key(0)
    hlo = jax.jit(lambda k: networks.init_batched(net, k, jnp.zeros((4,)))).lower(key).as_text()
    plain = jax.jit(lambda k: net.init(k, jnp.zeros((4,)))).lower(key).as_text()
    assert hlo.count("erf_inv") < plain.count("erf_inv")

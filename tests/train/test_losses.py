"""Loss pieces against hand-worked values, and the DQN loss against a direct recomputation."""

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

from train.algos import losses, networks
from train.algos.dqn import DQNConfig, dqn_loss
from train.core import ActionSpec, Transition


def test_huber_quadratic_inside_linear_outside():
    # 0.5^2 / 2 = 0.125; |2| > 1: 1 * (2 - 0.5) = 1.5; delta 2, |-3| > 2: 2 * (3 - 1) = 4.
    np.testing.assert_allclose(losses.huber(jnp.array([0.5, 2.0])), [0.125, 1.5])
    np.testing.assert_allclose(losses.huber(jnp.array(-3.0), delta=2.0), 4.0)


def test_clipped_policy_loss_by_hand():
    # ratios r = [1.5, 0.5, 1.0], advantages [1, 1, -1], clip 0.2:
    #   sample 0: max(-1.5, -1.2) = -1.2 (clipped: no reward for pushing r past 1.2)
    #   sample 1: max(-0.5, -0.8) = -0.5 (the pessimistic unclipped term)
    #   sample 2: max(1, 1) = 1
    # loss = (-1.2 - 0.5 + 1) / 3; clipped fraction 2/3;
    # approx KL = mean((r - 1) - log r) = ((0.5 - ln 1.5) + (-0.5 - ln 0.5) + 0) / 3.
    old = jnp.zeros(3)
    new = jnp.log(jnp.array([1.5, 0.5, 1.0]))
    loss, kl, frac = losses.clipped_policy_loss(new, old, jnp.array([1.0, 1.0, -1.0]), 0.2)
    np.testing.assert_allclose(loss, -0.7 / 3, rtol=1e-6)
    np.testing.assert_allclose(frac, 2 / 3, rtol=1e-6)
    want_kl = ((0.5 - np.log(1.5)) + (-0.5 - np.log(0.5))) / 3
    np.testing.assert_allclose(kl, want_kl, rtol=1e-5)


def test_weights_drop_samples_from_the_policy_loss():
    old = jnp.zeros(3)
    new = jnp.log(jnp.array([1.5, 0.5, 1.0]))
    adv = jnp.array([1.0, 1.0, -1.0])
    loss, _, _ = losses.clipped_policy_loss(new, old, adv, 0.2, jnp.array([1.0, 0.0, 1.0]))
    np.testing.assert_allclose(loss, (-1.2 + 1.0) / 2, rtol=1e-6)


def test_value_loss_plain_and_clipped():
    # v = [1, 2], v_old = [0, 2], R = [2, 0]. Unclipped: 0.5 * mean([1, 4]) = 1.25.
    # Clipped at 0.5: v_clip = [0.5, 2], errors [2.25, 4]; max with [1, 4] -> [2.25, 4];
    # 0.5 * mean = 1.5625.
    v, old, ret = jnp.array([1.0, 2.0]), jnp.array([0.0, 2.0]), jnp.array([2.0, 0.0])
    np.testing.assert_allclose(losses.value_loss(v, old, ret, None), 1.25)
    np.testing.assert_allclose(losses.value_loss(v, old, ret, 0.5), 1.5625)


def test_q_learning_targets_plain_and_double():
    # r = [1, 2], terminated [F, T], gamma 0.5, Q_target(s') = [[1, 3], [5, 7]].
    # Plain: [1 + 0.5 * 3, 2 + 0] = [2.5, 2].
    # Double, online Q(s') = [[2, 0], [0, 1]] picks a* = [0, 1]: [1 + 0.5 * 1, 2] = [1.5, 2].
    r, term = jnp.array([1.0, 2.0]), jnp.array([False, True])
    qt = jnp.array([[1.0, 3.0], [5.0, 7.0]])
    qo = jnp.array([[2.0, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(losses.q_learning_target(r, term, qt, None, 0.5), [2.5, 2.0])
    np.testing.assert_allclose(losses.q_learning_target(r, term, qt, qo, 0.5), [1.5, 2.0])


def test_weighted_normalize():
    # weights drop the 100: mean 2, std 1 over [1, 3].
    out = losses.normalize(jnp.array([1.0, 3.0, 100.0]), jnp.array([1.0, 1.0, 0.0]))
    np.testing.assert_allclose(out[:2], [-1.0, 1.0], rtol=1e-6)


@pytest.mark.parametrize("huber_delta", [1.0, None])
def test_dqn_loss_matches_direct_computation(huber_delta):
    spec = ActionSpec(nvec=(3,), scalar=True)
    config = DQNConfig(double_q=True, dueling=False, gamma=0.9, widths=(8,),
                       huber_delta=huber_delta)
    net = networks.QNetwork(nvec=spec.nvec, widths=config.widths, dueling=False)
    k1, k2, k3 = jax.random.split(jax.random.key(0), 3)
    params = net.init(k1, jnp.zeros((2,)))
    target = net.init(k2, jnp.zeros((2,)))
    b = 6
    obs = jax.random.normal(k3, (b, 2))
    next_obs = obs[::-1] + 0.5
    mask = jnp.ones((b, 3), bool).at[0, 1].set(False)
    batch = Transition(
        obs=obs, action=jnp.arange(b) % 3, reward=jnp.linspace(-3, 3, b),
        terminated=jnp.arange(b) % 4 == 0, truncated=jnp.zeros(b, bool), next_obs=next_obs,
        mask=mask, next_mask=mask,
    )
    loss, _ = dqn_loss(params, target, net, spec, config, batch)
    q = np.asarray(net.apply(params, obs))
    qn_online = np.where(mask, np.asarray(net.apply(params, next_obs)), -1e9)
    qn_target = np.where(mask, np.asarray(net.apply(target, next_obs)), -1e9)
    want = []
    for i in range(b):
        a_star = qn_online[i].argmax()
        y = batch.reward[i] + 0.9 * (1 - batch.terminated[i]) * qn_target[i, a_star]
        td = q[i, batch.action[i]] - y
        quadratic = huber_delta is None or abs(td) <= huber_delta
        want.append(0.5 * td**2 if quadratic else abs(td) - 0.5)
    np.testing.assert_allclose(loss, np.mean(want), rtol=1e-5)


@pytest.mark.parametrize("double_q", [True, False])
def test_dqn_gradient_treats_the_target_as_a_constant(double_q):
    # The gradient must come only from Q(obs, a): equal to the gradient of the Huber loss against
    # targets computed by hand (plain DQN: max of the target net; double Q: the online argmax).
    spec = ActionSpec(nvec=(3,), scalar=True)
    config = DQNConfig(double_q=double_q, dueling=False, gamma=0.9, widths=(8,))
    net = networks.QNetwork(nvec=spec.nvec, widths=config.widths, dueling=False)
    k1, k2, k3 = jax.random.split(jax.random.key(1), 3)
    params, target_params = net.init(k1, jnp.zeros((2,))), net.init(k2, jnp.zeros((2,)))
    b = 5
    obs = jax.random.normal(k3, (b, 2))
    mask = jnp.ones((b, 3), bool)
    batch = Transition(
        obs=obs, action=jnp.arange(b) % 3, reward=jnp.ones(b), terminated=jnp.arange(b) == 2,
        truncated=jnp.zeros(b, bool), next_obs=obs * 2.0 + 1.0, mask=mask, next_mask=mask,
    )
    qt = np.asarray(net.apply(target_params, batch.next_obs))
    qo = np.asarray(net.apply(params, batch.next_obs))
    best = qt[np.arange(b), qo.argmax(1)] if double_q else qt.max(1)
    y = jnp.asarray(1.0 + 0.9 * (1 - np.asarray(batch.terminated)) * best)

    def by_hand(p):
        q = net.apply(p, obs)[jnp.arange(b), batch.action]
        return losses.huber(q - y).mean()

    got = jax.grad(lambda p: dqn_loss(p, target_params, net, spec, config, batch)[0])(params)
    want = jax.grad(by_hand)(params)
    for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-5, atol=1e-7)


def test_entropy_bonus_schedule_by_hand():
    from train.algos.ppo import PPOConfig

    # 4 envs x 8 steps = 32 samples an update, 64 steps -> 2 updates x 2 epochs x 2 = 8 steps.
    cfg = PPOConfig(total_timesteps=64, num_envs=4, n_steps=8, num_minibatches=2,
                    update_epochs=2, ent_coef=0.2, ent_coef_final=0.0)
    assert cfg.total_grad_steps == 8
    got = [float(cfg.entropy_coef(jnp.asarray(s))) for s in (0, 2, 4, 8, 12)]
    np.testing.assert_allclose(got, [0.2, 0.15, 0.1, 0.0, 0.0], atol=1e-7)
    assert cfg.replace(ent_coef_final=None).entropy_coef(jnp.asarray(4)) == 0.2


def test_ppo_update_anneals_its_entropy_bonus_by_gradient_steps():
    # The update at gradient step s of a schedule equals the update of a constant bonus at the
    # schedule's value for s: 0.2 at the start, 0.1 half way, 0 at the end.
    from train.algos.learner import Batch
    from train.algos.ppo import PPOConfig

    spec = ActionSpec((3, 2), scalar=False)
    cfg = PPOConfig(total_timesteps=64, num_envs=4, n_steps=8, num_minibatches=2,
                    update_epochs=2, ent_coef=0.2, ent_coef_final=0.0, widths=(8,),
                    # smooth in the parameters (no clipping; eps >> |g|, so Adam flips no signs),
                    # so float rounding in the schedule cannot flip a sample across a clip edge
                    learning_rate=0.5, anneal_lr=False, adam_eps=1.0, clip_eps=1e3,
                    clip_value=None, max_grad_norm=1e6)
    t, n = 8, 4
    k = jax.random.split(jax.random.key(3), 6)
    tr = Transition(
        obs=jax.random.normal(k[0], (t, n, 5)),
        action=jnp.stack([jax.random.randint(k[1], (t, n), 0, 3),
                          jax.random.randint(k[2], (t, n), 0, 2)], -1),
        reward=jax.random.normal(k[3], (t, n)), terminated=jnp.zeros((t, n), bool),
        truncated=jnp.zeros((t, n), bool), next_obs=jax.random.normal(k[4], (t, n, 5)),
        mask=jnp.ones((t, n, 5), bool), next_mask=jnp.ones((t, n, 5), bool))
    extras = {"log_prob": jnp.full((t, n), -1.5), "value": jnp.zeros((t, n))}
    valid = jnp.ones((t, n), bool).at[0, 0].set(False)
    scheduled = cfg.learner(spec, 5)
    state = scheduled.init(jax.random.key(0))

    def params_after(learner, grad_steps):
        s = state.replace(grad_steps=jnp.asarray(grad_steps, jnp.int32))
        new, _ = learner.update(s, Batch(tr, extras, valid), jax.random.key(1), 0, 32)
        return jax.flatten_util.ravel_pytree(new.params)[0]

    for steps, coef in ((0, 0.2), (4, 0.1), (8, 0.0)):
        constant = cfg.replace(ent_coef=coef, ent_coef_final=None).learner(spec, 5)
        np.testing.assert_allclose(params_after(scheduled, steps), params_after(constant, steps),
                                   atol=1e-5)
    ends = np.abs(params_after(scheduled, 0) - params_after(scheduled, 8)).max()
    assert ends > 1e-3, ends

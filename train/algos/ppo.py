"""PPO (clipped objective, truncation-aware GAE): `PPOConfig` and the `PPO` learner
(`train.algos.learner`), used by flat-env training and by learning nodes alike.

One *update* learns from a rollout chunk (`n_steps` steps of every environment): GAE, then
`update_epochs` epochs of `num_minibatches` shuffled minibatches.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from train.algos import losses, networks
from train.algos.learner import Batch, LearnerState, check_config
from train.algos.returns import gae
from train.algos.trainer import make_train
from train.core import ActionSpec, Transition


@dataclass(frozen=True)
class PPOConfig:
    """PPO settings. Defaults train CartPole-like tasks; see the presets for the thesis's."""

    total_timesteps: int = 500_000
    num_envs: int = 8
    n_steps: int = 128
    num_minibatches: int = 4
    update_epochs: int = 4
    learning_rate: float = 2.5e-4
    anneal_lr: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    clip_value: float | None = 0.2  # None: unclipped value loss
    ent_coef: float = 0.01
    ent_coef_final: float | None = None  # anneal the bonus linearly to this over the run
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    adam_eps: float = 1e-5
    normalize_advantages: bool = True
    widths: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    shared_torso: bool = False
    flat_optimizer: bool = True  # clip and Adam over one concatenated vector: fewer, larger ops
    updates_per_call: int = 1
    max_resets_per_step: int | None = None
    eval_max_steps: int = 100_000

    def __post_init__(self) -> None:
        check_config(self, ("total_timesteps", "num_envs", "n_steps", "num_minibatches",
                            "update_epochs", "updates_per_call"), "num_envs * n_steps")
        if self.num_updates < 1:
            raise ValueError(
                f"PPOConfig.total_timesteps={self.total_timesteps} is less than one rollout "
                f"(num_envs * n_steps = {self.num_envs * self.n_steps})"
            )
        if (self.num_envs * self.n_steps) % self.num_minibatches:
            raise ValueError(
                f"PPOConfig.num_minibatches={self.num_minibatches} must divide num_envs * n_steps"
                f" = {self.num_envs * self.n_steps}"
            )

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.n_steps

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.num_minibatches

    @property
    def num_updates(self) -> int:
        return self.total_timesteps // self.batch_size

    @property
    def rollout_steps(self) -> int:
        """Steps of every environment per update (the rollout chunk's length)."""
        return self.n_steps

    def learner(self, spec: ActionSpec, obs_size: int, reward_scale: float = 1.0,
                discounted: bool = False) -> PPO:
        """The PPO learner with these settings for one action space and observation size
        (`reward_scale` is accepted for the common interface; PPO has no use for it)."""
        del reward_scale
        if discounted:
            raise ValueError("transitions spanning several ticks (option credit) need DQN; "
                             "PPO's GAE works tick by tick")
        return PPO(self, spec, obs_size)

    @property
    def total_grad_steps(self) -> int:
        return self.num_updates * self.update_epochs * self.num_minibatches

    def entropy_coef(self, grad_steps: jax.Array) -> jax.Array | float:
        """The entropy bonus after `grad_steps` gradient steps: `ent_coef`, or annealed linearly
        to `ent_coef_final` over the run's gradient steps as `anneal_lr` anneals the rate."""
        if self.ent_coef_final is None:
            return self.ent_coef
        frac = jnp.clip(grad_steps / self.total_grad_steps, 0.0, 1.0)
        return self.ent_coef + (self.ent_coef_final - self.ent_coef) * frac

    def replace(self, **changes: Any) -> PPOConfig:
        return replace(self, **changes)

    @classmethod
    def stable_baselines(cls, **changes: Any) -> PPOConfig:
        """Stable-Baselines (2.x) PPO2 defaults, as the thesis ran: one environment, constant
        learning rate, value clipping at the policy's clip range (PPO2's `cliprange_vf=None`)."""
        base = cls(
            num_envs=1, n_steps=128, num_minibatches=4, update_epochs=4, learning_rate=2.5e-4,
            anneal_lr=False, gamma=0.99, gae_lambda=0.95, clip_eps=0.2, clip_value=0.2,
            ent_coef=0.01, vf_coef=0.5, max_grad_norm=0.5, adam_eps=1e-5, widths=(64, 64),
            activation="tanh", shared_torso=False, total_timesteps=128 * 1000,
        )
        return base.replace(**changes)

    @classmethod
    def cartpole(cls, **changes: Any) -> PPOConfig:
        """Settings that solve gymnax CartPole-v1 quickly on a CPU (many envs, short rollouts)."""
        base = cls(
            num_envs=32, n_steps=64, num_minibatches=4, update_epochs=4, learning_rate=2.5e-3,
            anneal_lr=True, gamma=0.99, gae_lambda=0.95, clip_eps=0.2, clip_value=None,
            ent_coef=0.0, vf_coef=0.5, max_grad_norm=0.5, total_timesteps=32 * 64 * 100,
            updates_per_call=10,
        )
        return base.replace(**changes)


@struct.dataclass
class Rollout:
    """A time-major (T, N) batch of transitions with the behaviour policy's log-probs and values.

    `weights` (T, N) weight each step in the losses (0: not this learner's step), None for all 1.
    """

    transition: Transition
    log_prob: jax.Array
    value: jax.Array
    weights: jax.Array | None = None


def make_network(config: PPOConfig, spec: ActionSpec) -> networks.ActorCritic:
    return networks.ActorCritic(
        nvec=spec.nvec, widths=config.widths, activation=config.activation,
        shared_torso=config.shared_torso,
    )


def make_optimizer(config: PPOConfig) -> optax.GradientTransformation:
    """clip_by_global_norm then Adam, its rate linearly annealed to 0 over the run if asked.

    `flat_optimizer` runs both on the parameters raveled into one vector: the same arithmetic
    (up to the global norm's summation order) in a handful of ops instead of a few per leaf,
    which is what a small MLP's update costs on a CPU (the train benchmark profiles both)."""
    if config.anneal_lr:
        lr = optax.linear_schedule(config.learning_rate, 0.0, config.total_grad_steps)
    else:
        lr = config.learning_rate
    tx = optax.chain(
        optax.clip_by_global_norm(config.max_grad_norm), optax.adam(lr, eps=config.adam_eps)
    )
    return optax.flatten(tx) if config.flat_optimizer else tx


def policy_step(
    network: nn.Module,
    spec: ActionSpec,
    params: Any,
    obs: jax.Array,
    mask: jax.Array | None,
    key: jax.Array,
    greedy: bool = False,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Sample (or argmax) an action; extras carry `log_prob` and `value` for the update."""
    logits, value = network.apply(params, obs)
    logits = networks.apply_mask(logits, mask)
    if greedy:
        action = networks.greedy_action(spec, logits)
    else:
        action = networks.sample_action(key, spec, logits)
    return action, {"log_prob": networks.log_prob(spec, logits, action), "value": value}


def ppo_loss(
    params: Any,
    network: nn.Module,
    spec: ActionSpec,
    config: PPOConfig,
    batch: dict[str, jax.Array],
    ent_coef: jax.Array | float | None = None,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The PPO objective on one minibatch of flat samples: policy + vf_coef * value - ent * H
    (`ent_coef` overrides the config's bonus, for a schedule)."""
    logits, values = network.apply(params, batch["obs"])
    logits = networks.apply_mask(logits, batch["mask"])
    weights = batch.get("weights")
    adv = batch["advantages"]
    if config.normalize_advantages:
        adv = losses.normalize(adv, weights)
    pg_loss, approx_kl, clip_frac = losses.clipped_policy_loss(
        networks.log_prob(spec, logits, batch["action"]), batch["log_prob"], adv,
        config.clip_eps, weights,
    )
    v_loss = losses.value_loss(values, batch["value"], batch["returns"], config.clip_value,
                               weights)
    ent = losses.weighted_mean(networks.entropy(spec, logits), weights)
    if ent_coef is None:
        ent_coef = config.ent_coef
    total = pg_loss + config.vf_coef * v_loss - ent_coef * ent
    return total, {
        "loss": total, "policy_loss": pg_loss, "value_loss": v_loss, "entropy": ent,
        "approx_kl": approx_kl, "clip_frac": clip_frac,
    }


def update_from_rollout(
    network: nn.Module,
    spec: ActionSpec,
    config: PPOConfig,
    tx: optax.GradientTransformation,
    params: Any,
    opt_state: Any,
    rollout: Rollout,
    key: jax.Array,
    contiguous: bool = False,
    ent_coef: jax.Array | float | None = None,
) -> tuple[Any, Any, dict[str, jax.Array]]:
    """GAE, then `update_epochs` epochs of `num_minibatches` shuffled minibatches.

    Values of the next observations come from the current critic, so the rollout only needs what
    the behaviour policy produced. `contiguous=True` promises that next_obs[t] is obs[t + 1]
    unless step t ended, and that `params` are the behaviour policy's: then the critic runs only
    on the last step's next_obs (and on all of them only when an episode was truncated).
    `ent_coef` overrides the config's entropy bonus (`PPOConfig.entropy_coef`'s schedule).
    Metrics are minibatch means.
    """
    tr = rollout.transition
    next_values = _next_values(network, params, rollout, contiguous)
    advantages, returns = gae(
        tr.reward, rollout.value, next_values, tr.terminated, tr.truncated,
        config.gamma, config.gae_lambda,
    )
    flat = {
        "obs": tr.obs, "action": tr.action, "mask": tr.mask, "log_prob": rollout.log_prob,
        "value": rollout.value, "advantages": advantages, "returns": returns,
    }
    if rollout.weights is not None:
        flat["weights"] = rollout.weights
    n = tr.reward.size
    flat = jax.tree.map(lambda x: x.reshape((n,) + x.shape[2:]), flat)
    n_mb = config.num_minibatches
    if n % n_mb:
        raise ValueError(f"rollout of {n} samples does not split into {n_mb} minibatches")
    grad_fn = jax.value_and_grad(ppo_loss, has_aux=True)

    def minibatch_step(carry, mb):
        params, opt_state = carry
        (_, metrics), grads = grad_fn(params, network, spec, config, mb, ent_coef)
        updates, opt_state = tx.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), metrics

    # One shuffle per epoch, drawn in its loop iteration: measured faster on a CPU than drawing
    # and gathering every epoch's minibatches before one scan (same values).
    def epoch(carry, key):
        perm = jax.random.permutation(key, n)
        mbs = jax.tree.map(lambda x: x[perm].reshape((n_mb, n // n_mb) + x.shape[1:]), flat)
        return jax.lax.scan(minibatch_step, carry, mbs)

    (params, opt_state), metrics = jax.lax.scan(
        epoch, (params, opt_state), jax.random.split(key, config.update_epochs)
    )
    return params, opt_state, jax.tree.map(jnp.mean, metrics)


def _next_values(network: nn.Module, params: Any, rollout: Rollout, contiguous: bool) -> jax.Array:
    tr = rollout.transition

    def critic(obs):
        return network.apply(params, obs, method=networks.ActorCritic.value)

    if not contiguous:
        return critic(tr.next_obs)
    shifted = jnp.concatenate([rollout.value[1:], critic(tr.next_obs[-1])[None]])
    return jax.lax.cond(
        tr.truncated[:-1].any(),
        lambda: jnp.where(tr.truncated, critic(tr.next_obs), shifted),
        lambda: shifted,
    )


class PPO:
    """The PPO learner: a sampled (explore 1) or argmax (explore 0) policy, GAE and the clipped
    objective; steps that are not the learner's (`Batch.valid`) weigh 0 and cut its episodes."""

    name = "ppo"

    def __init__(self, config: PPOConfig, spec: ActionSpec, obs_size: int) -> None:
        self.config, self.spec, self.obs_size = config, spec, int(obs_size)
        self.network = make_network(config, spec)
        self.tx = make_optimizer(config)

    def init(self, key: jax.Array, params: Any = None) -> LearnerState:
        if params is None:
            params = networks.init_batched(self.network, key,
                                           jnp.zeros((self.obs_size,), jnp.float32))
        zero = jnp.zeros((), jnp.int32)
        return LearnerState(params, None, self.tx.init(params), None, zero, zero)

    def act_params(self, net: Any, explore: Any = 0.0, temperature: Any = None
                   ) -> dict[str, Any]:
        if temperature is not None:
            raise ValueError("a softmax temperature is for DQN (PPO samples its own policy)")
        return {"net": net, "explore": jnp.asarray(explore, jnp.float32)}

    def act(self, params: dict[str, Any], obs: jax.Array, mask: jax.Array | None,
            key: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        logits, value = self.network.apply(params["net"], obs)
        logits = networks.apply_mask(logits, mask)
        sampled = networks.sample_action(key, self.spec, logits)
        greedy = networks.greedy_action(self.spec, logits)
        action = jnp.where(params["explore"] > 0, sampled, greedy)
        return action, {"log_prob": networks.log_prob(self.spec, logits, action), "value": value}

    def explore(self, state: LearnerState, env_steps: jax.Array) -> jax.Array:
        return jnp.ones((), jnp.float32)

    def final_explore(self) -> float:
        return 1.0

    def update(self, state: LearnerState, batch: Batch, key: jax.Array,
               env_steps_before: jax.Array, env_steps: jax.Array
               ) -> tuple[LearnerState, dict[str, jax.Array]]:
        cfg = self.config
        tr = batch.transition
        steps = cfg.update_epochs * cfg.num_minibatches
        ent_coef = cfg.entropy_coef(state.grad_steps)
        if batch.valid is None:
            rollout = Rollout(tr, batch.extras["log_prob"], batch.extras["value"])
            params, opt_state, metrics = update_from_rollout(
                self.network, self.spec, cfg, self.tx, state.params, state.opt_state, rollout,
                key, contiguous=True, ent_coef=ent_coef)
            seen = state.seen + tr.reward.size
            grad_steps = state.grad_steps + steps
        else:
            valid = batch.valid
            rollout = Rollout(tr.replace(terminated=tr.terminated | ~valid),
                              batch.extras["log_prob"], batch.extras["value"],
                              valid.astype(jnp.float32))
            params, opt_state, metrics = update_from_rollout(
                self.network, self.spec, cfg, self.tx, state.params, state.opt_state, rollout,
                key, ent_coef=ent_coef)
            # A chunk with none of the learner's steps teaches nothing: keep the old state.
            any_valid = valid.any()
            params = jax.tree.map(lambda n, o: jnp.where(any_valid, n, o), params, state.params)
            opt_state = jax.tree.map(lambda n, o: jnp.where(any_valid, n, o), opt_state,
                                     state.opt_state)
            seen = state.seen + valid.sum(dtype=jnp.int32)
            grad_steps = state.grad_steps + jnp.where(any_valid, steps, 0)
        return state.replace(params=params, opt_state=opt_state, seen=seen,
                             grad_steps=grad_steps), {**metrics, "grad_steps": grad_steps}


__all__ = [
    "PPO", "PPOConfig", "Rollout", "make_train", "policy_step", "ppo_loss",
    "update_from_rollout",
]

"""DQN (double Q, dueling, Huber loss, target network, replay in JAX): `DQNConfig` and the `DQN`
learner (`train.algos.learner`), used by flat-env training and by learning nodes alike.

One *update* learns from a rollout chunk (`train_freq` steps of every environment): the chunk
goes into the replay buffer, then (once `learning_starts` transitions are stored)
`gradient_steps` optimiser steps are taken.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from train.algos import losses, networks
from train.algos.buffers import ReplayBuffer, add_valid, buffer_add, buffer_init, buffer_sample
from train.algos.learner import Batch, LearnerState, check_config
from train.algos.returns import n_step_transitions
from train.algos.trainer import make_train
from train.core import ActionSpec, Transition, example_transition


@dataclass(frozen=True)
class DQNConfig:
    """DQN settings; `stable_baselines()` is the thesis's preset, `cartpole()` a fast one."""

    total_timesteps: int = 100_000
    num_envs: int = 1
    buffer_size: int = 50_000
    learning_rate: float = 5e-4
    anneal_lr: bool = False  # linear decay to 0 over the run's gradient steps
    batch_size: int = 32
    gamma: float = 0.99
    learning_starts: int = 1000
    train_freq: int = 1
    gradient_steps: int = 1
    target_update_interval: int = 500  # env steps between target updates
    tau: float = 1.0  # 1: hard copy; < 1: polyak averaging at each target update
    exploration_fraction: float = 0.1
    exploration_initial_eps: float = 1.0
    exploration_final_eps: float = 0.02
    # Uniform random actions until learning_starts (SB3); False: the epsilon schedule from step 0
    # (Stable-Baselines 2, the thesis's library).
    random_until_learning_starts: bool = True
    double_q: bool = True
    dueling: bool = True
    max_grad_norm: float = 10.0
    flat_optimizer: bool = False  # one raveled vector: faster for 64-64, slower for 256-256
    adam_eps: float = 1e-8
    huber_delta: float | None = 1.0  # None: squared error (0.5 * td^2)
    n_step: int = 1  # multi-step targets over up to n consecutive steps of a rollout chunk
    widths: tuple[int, ...] = (64, 64)
    activation: str = "relu"
    updates_per_call: int = 100
    max_resets_per_step: int | None = None
    eval_max_steps: int = 100_000

    def __post_init__(self) -> None:
        check_config(self, ("total_timesteps", "num_envs", "buffer_size", "batch_size",
                            "train_freq", "gradient_steps", "target_update_interval",
                            "updates_per_call"), "num_envs * train_freq")
        if self.n_step < 1:
            raise ValueError(f"DQNConfig.n_step must be >= 1, got {self.n_step}")
        if self.learning_starts < 0:
            raise ValueError(f"DQNConfig.learning_starts must be >= 0, got {self.learning_starts}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"DQNConfig.tau must be in (0, 1], got {self.tau}")
        if not 0.0 <= self.exploration_fraction <= 1.0:
            raise ValueError(
                f"DQNConfig.exploration_fraction must be in [0, 1], got {self.exploration_fraction}"
            )
        if self.num_envs * self.train_freq > self.buffer_size:
            raise ValueError(
                f"DQNConfig.buffer_size={self.buffer_size} must hold one rollout chunk of "
                f"num_envs * train_freq = {self.num_envs * self.train_freq}"
            )
        if self.num_updates < 1:
            raise ValueError(
                f"DQNConfig.total_timesteps={self.total_timesteps} is less than one update "
                f"(num_envs * train_freq = {self.steps_per_update})"
            )

    @property
    def steps_per_update(self) -> int:
        return self.num_envs * self.train_freq

    @property
    def rollout_steps(self) -> int:
        """Steps of every environment per update (the rollout chunk's length)."""
        return self.train_freq

    def learner(self, spec: ActionSpec, obs_size: int, reward_scale: float = 1.0,
                discounted: bool = False) -> DQN:
        """The DQN learner with these settings for one action space and observation size;
        `discounted`: its transitions carry their own discount (semi-MDP options)."""
        return DQN(self, spec, obs_size, reward_scale, discounted)

    @property
    def num_updates(self) -> int:
        return self.total_timesteps // self.steps_per_update

    def replace(self, **changes: Any) -> DQNConfig:
        return replace(self, **changes)

    @classmethod
    def stable_baselines(cls, **changes: Any) -> DQNConfig:
        """Stable-Baselines (2.x) DQN defaults, as the thesis ran: one env, lr 5e-4, replay
        50,000, 10% linear exploration to 0.02, train every step on 32 samples after 1,000 steps,
        hard target copy every 500 steps, double Q, dueling 64-64 ReLU MLP, Huber loss, gradient
        norm clipped at 10, Adam."""
        base = cls(
            num_envs=1, buffer_size=50_000, learning_rate=5e-4, batch_size=32, gamma=0.99,
            learning_starts=1000, train_freq=1, gradient_steps=1, target_update_interval=500,
            tau=1.0, exploration_fraction=0.1, exploration_initial_eps=1.0,
            exploration_final_eps=0.02, random_until_learning_starts=False, double_q=True,
            dueling=True, max_grad_norm=10.0, adam_eps=1e-8, widths=(64, 64), activation="relu",
        )
        return base.replace(**changes)

    @classmethod
    def cartpole(cls, **changes: Any) -> DQNConfig:
        """Settings that solve gymnax CartPole-v1 on a CPU in 320k steps: 32 envs, 4 gradient
        steps of 128 per 32 env steps, squared-error TD loss (the Huber loss lets Q diverge at
        this learning rate), learning rate annealed to 0 (tests/train/test_cartpole.py)."""
        base = cls(
            total_timesteps=320_000, num_envs=32, buffer_size=50_000, learning_rate=1e-3,
            anneal_lr=True, batch_size=128, gamma=0.99, learning_starts=1000, train_freq=1,
            gradient_steps=4, target_update_interval=500, tau=1.0, exploration_fraction=0.2,
            exploration_final_eps=0.02, double_q=True, dueling=False, max_grad_norm=10.0,
            huber_delta=None, widths=(64, 64), activation="relu", updates_per_call=500,
        )
        return base.replace(**changes)


def make_network(config: DQNConfig, spec: ActionSpec) -> networks.QNetwork:
    return networks.QNetwork(
        nvec=spec.nvec, widths=config.widths, activation=config.activation,
        dueling=config.dueling,
    )


def make_optimizer(config: DQNConfig) -> optax.GradientTransformation:
    """clip_by_global_norm then Adam, at a constant rate or annealed linearly to 0; on the
    raveled parameters when `flat_optimizer` (fewer ops, the same arithmetic, but a copy of
    every parameter each step, which costs more than it saves for a 256-256 network)."""
    lr: Any = config.learning_rate
    if config.anneal_lr:
        learning_updates = config.num_updates - config.learning_starts // config.steps_per_update
        steps = max(learning_updates, 1) * config.gradient_steps
        lr = optax.linear_schedule(config.learning_rate, 0.0, steps)
    tx = optax.chain(
        optax.clip_by_global_norm(config.max_grad_norm), optax.adam(lr, eps=config.adam_eps)
    )
    return optax.flatten(tx) if config.flat_optimizer else tx


def epsilon_at(config: DQNConfig, env_steps: jax.Array) -> jax.Array:
    """Linear decay from the initial to the final epsilon over exploration_fraction of the run."""
    horizon = max(config.exploration_fraction * config.total_timesteps, 1.0)
    frac = jnp.clip(env_steps / horizon, 0.0, 1.0)
    return config.exploration_initial_eps + frac * (
        config.exploration_final_eps - config.exploration_initial_eps
    )


def behaviour_epsilon(config: DQNConfig, env_steps: jax.Array) -> jax.Array:
    """Epsilon for collecting data: 1 (uniform random actions) until `learning_starts` env steps,
    as Stable-Baselines3 fills its buffer (unless `random_until_learning_starts` is False), then
    the `epsilon_at` schedule."""
    eps = epsilon_at(config, env_steps)
    if not config.random_until_learning_starts:
        return eps
    return jnp.where(env_steps < config.learning_starts, 1.0, eps)


def policy_step(
    network: nn.Module,
    spec: ActionSpec,
    params: Any,
    obs: jax.Array,
    mask: jax.Array | None,
    key: jax.Array,
    epsilon: jax.Array | float = 0.0,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Epsilon-greedy over allowed actions for a batch (leading axis) or one observation.

    Each world explores independently: with probability epsilon its whole action is uniform
    over the allowed choices. Extras carry the masked Q-values.
    """
    q = networks.apply_mask(network.apply(params, obs), mask)
    greedy = networks.greedy_action(spec, q)
    if mask is None:
        mask = jnp.ones(q.shape, bool)
    explore_key, random_key = jax.random.split(key)
    batch = q.shape[:-1]
    random = networks.random_action(random_key, spec, mask, batch)
    explore = jax.random.uniform(explore_key, batch) < epsilon
    if not spec.scalar:
        explore = explore[..., None]
    return jnp.where(explore, random, greedy), {"q": q}


def dqn_targets(
    params: Any,
    target_params: Any,
    network: nn.Module,
    spec: ActionSpec,
    config: DQNConfig,
    batch: Transition,
) -> jax.Array:
    """TD targets (batch, sub-actions), no gradient: the target net on next_obs, and for double Q
    the online net on next_obs to pick a* (a forward pass only, outside the differentiated loss)."""
    next_obs = jax.lax.stop_gradient(batch.next_obs)
    next_target = networks.apply_mask(network.apply(target_params, next_obs), batch.next_mask)
    next_online = None
    if config.double_q:
        next_online = networks.apply_mask(
            network.apply(jax.lax.stop_gradient(params), next_obs), batch.next_mask
        )
    gamma = config.gamma if batch.discount is None else batch.discount
    targets = [
        losses.q_learning_target(
            batch.reward, batch.terminated, next_target[:, lo:hi],
            None if next_online is None else next_online[:, lo:hi], gamma,
        )
        for lo, hi in networks._slices(spec.nvec)
    ]
    return jax.lax.stop_gradient(jnp.stack(targets, axis=-1))


def dqn_loss(
    params: Any,
    target_params: Any,
    network: nn.Module,
    spec: ActionSpec,
    config: DQNConfig,
    batch: Transition,
    weights: jax.Array | None = None,
    target: jax.Array | None = None,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Mean Huber TD error over the batch and sub-actions (MultiDiscrete: one target per branch).

    The online net runs forward and backward on obs only; `target` (from `dqn_targets`, computed
    when None) holds the no-gradient passes on next_obs.
    """
    if target is None:
        target = dqn_targets(params, target_params, network, spec, config, batch)
    q = network.apply(params, batch.obs)
    q_taken = networks.select_q(spec, q, batch.action)
    td = q_taken - target
    if config.huber_delta is None:
        per_sample = (0.5 * td * td).mean(axis=-1)
    else:
        per_sample = losses.huber(td, config.huber_delta).mean(axis=-1)
    loss = losses.weighted_mean(per_sample, weights)
    return loss, {"loss": loss, "q_mean": q_taken.mean(), "td_abs": jnp.abs(td).mean()}


def update_from_batch(
    network: nn.Module,
    spec: ActionSpec,
    config: DQNConfig,
    tx: optax.GradientTransformation,
    params: Any,
    target_params: Any,
    opt_state: Any,
    batch: Transition,
    weights: jax.Array | None = None,
) -> tuple[Any, Any, dict[str, jax.Array]]:
    """One optimiser step on a sampled batch of transitions (leading axis = batch)."""
    target = dqn_targets(params, target_params, network, spec, config, batch)
    grads, metrics = jax.grad(dqn_loss, has_aux=True)(
        params, target_params, network, spec, config, batch, weights, target
    )
    updates, opt_state = tx.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state, metrics


def update_target(config: DQNConfig, params: Any, target_params: Any) -> Any:
    """Hard copy (tau = 1) or polyak step toward the online parameters."""
    if config.tau >= 1.0:
        return params
    return optax.incremental_update(params, target_params, config.tau)


class DQN:
    """The DQN learner: epsilon-greedy (or softmax, see `act_params`) acting, replay, double-Q
    targets, target network. `reward_scale` is the scale the node's rewards were multiplied by,
    so a softmax temperature can be given in the reward's own units."""

    name = "dqn"

    def __init__(self, config: DQNConfig, spec: ActionSpec, obs_size: int,
                 reward_scale: float = 1.0, discounted: bool = False) -> None:
        self.config, self.spec, self.obs_size = config, spec, int(obs_size)
        self.reward_scale = float(reward_scale)
        # n-step transitions carry their own discount, as options do
        self.discounted = bool(discounted) or config.n_step > 1
        self.network = make_network(config, spec)
        self.tx = make_optimizer(config)

    def init(self, key: jax.Array, params: Any = None) -> LearnerState:
        if params is None:
            params = networks.init_batched(self.network, key,
                                           jnp.zeros((self.obs_size,), jnp.float32))
        buffer = buffer_init(example_transition(self.obs_size, self.spec, self.discounted),
                             self.config.buffer_size)
        zero = jnp.zeros((), jnp.int32)
        return LearnerState(params, params, self.tx.init(params), buffer, zero, zero)

    def act_params(self, net: Any, explore: Any = 0.0, temperature: Any = None
                   ) -> dict[str, Any]:
        """`explore` is epsilon; a `temperature` (reward units) switches to sampling from the
        softmax of the Q-values (Stable-Baselines 2's `predict(deterministic=False)` at 1)."""
        params = {"net": net, "explore": jnp.asarray(explore, jnp.float32)}
        if temperature is not None:
            params["temperature"] = jnp.asarray(temperature, jnp.float32)
        return params

    def act(self, params: dict[str, Any], obs: jax.Array, mask: jax.Array | None,
            key: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        if "temperature" in params:  # Q-values back in reward units, then a softmax sample
            q = self.network.apply(params["net"], obs) / (self.reward_scale
                                                           * params["temperature"])
            return networks.sample_action(key, self.spec, networks.apply_mask(q, mask)), {}
        action, _ = policy_step(self.network, self.spec, params["net"], obs, mask, key,
                                params["explore"])
        return action, {}

    def explore(self, state: LearnerState, env_steps: jax.Array) -> jax.Array:
        return jnp.asarray(behaviour_epsilon(self.config, env_steps), jnp.float32)

    def final_explore(self) -> float:
        return float(self.config.exploration_final_eps)

    def update(self, state: LearnerState, batch: Batch, key: jax.Array,
               env_steps_before: jax.Array, env_steps: jax.Array
               ) -> tuple[LearnerState, dict[str, jax.Array]]:
        cfg = self.config
        transition = batch.transition
        if cfg.n_step > 1:
            transition = n_step_transitions(transition, batch.valid, cfg.gamma, cfg.n_step)
        flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), transition)
        flat = flat.replace(next_mask=networks.allow_all_if_empty(flat.next_mask,
                                                                  self.spec.nvec))
        if batch.valid is None:
            buffer = buffer_add(state.buffer, flat)
            count = jnp.asarray(flat.reward.shape[0], jnp.int32)
        else:
            valid = batch.valid.reshape(-1)
            buffer = add_valid(state.buffer, flat, valid)
            count = valid.sum(dtype=jnp.int32)
        seen = state.seen + count
        learning = (seen >= cfg.learning_starts) & (buffer.size >= 1)

        def learn(carry, k):
            params, opt_state = carry
            sample = buffer_sample(k, buffer, cfg.batch_size)
            params, opt_state, metrics = update_from_batch(
                self.network, self.spec, cfg, self.tx, params, state.target_params, opt_state,
                sample)
            return (params, opt_state), metrics

        def do_learn(args):
            carry, metrics = jax.lax.scan(learn, args, jax.random.split(key, cfg.gradient_steps))
            return carry, jax.tree.map(jnp.mean, metrics)

        def skip_learn(args):
            zero = jnp.zeros((), jnp.float32)
            return args, {"loss": zero, "q_mean": zero, "td_abs": zero}

        (params, opt_state), metrics = jax.lax.cond(
            learning, do_learn, skip_learn, (state.params, state.opt_state))
        interval = cfg.target_update_interval
        crossed = (env_steps // interval) > (env_steps_before // interval)
        target = jax.tree.map(
            lambda new, old: jnp.where(learning & crossed, new, old),
            update_target(cfg, params, state.target_params), state.target_params)
        grad_steps = state.grad_steps + jnp.where(learning, cfg.gradient_steps, 0)
        metrics = {**metrics, "epsilon": behaviour_epsilon(cfg, env_steps),
                   "buffer_size": buffer.size, "grad_steps": grad_steps}
        return state.replace(params=params, target_params=target, opt_state=opt_state,
                             buffer=buffer, seen=seen, grad_steps=grad_steps), metrics


__all__ = [
    "DQN", "DQNConfig", "ReplayBuffer", "Transition", "behaviour_epsilon", "dqn_loss",
    "dqn_targets", "epsilon_at", "make_train", "policy_step", "update_from_batch",
    "update_target",
]

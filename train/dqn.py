"""DQN (double Q, dueling, Huber loss, target network, replay in JAX) as one jittable run.

One *update* steps every environment `train_freq` times, then (once `learning_starts` transitions
are stored) takes `gradient_steps` optimiser steps. The pure pieces `policy_step` and
`update_from_batch` are separate from the environment loop, for callers with their own rollout.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from train import losses, networks
from train.buffers import ReplayBuffer, buffer_add, buffer_init, buffer_sample
from train.envs import ActionSpec, EnvBatch, FunctionalEnv, evaluate_policy
from train.ppo import episode_metrics, run_chunks
from train.types import Trainer, TrainerState, Transition, check_config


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
    widths: tuple[int, ...] = (64, 64)
    activation: str = "relu"
    updates_per_call: int = 100
    max_resets_per_step: int | None = None
    eval_max_steps: int = 100_000

    def __post_init__(self) -> None:
        check_config(self, ("total_timesteps", "num_envs", "buffer_size", "batch_size",
                            "train_freq", "gradient_steps", "target_update_interval",
                            "updates_per_call"), "num_envs * train_freq")
        if self.learning_starts < 0:
            raise ValueError(f"DQNConfig.learning_starts must be >= 0, got {self.learning_starts}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"DQNConfig.tau must be in (0, 1], got {self.tau}")
        if not 0.0 <= self.exploration_fraction <= 1.0:
            raise ValueError(
                f"DQNConfig.exploration_fraction must be in [0, 1], got {self.exploration_fraction}"
            )
        if self.num_envs > self.buffer_size:
            raise ValueError(
                f"DQNConfig.buffer_size={self.buffer_size} must hold one step of num_envs="
                f"{self.num_envs}"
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
        steps of 128 per 32 env steps, squared-error TD loss, learning rate annealed to 0.

        Measured, 100 greedy episodes each: keys `jax.random.key(0..4)` vmapped 224, 500, 500,
        500, 481; keys `split(key(0), 5)` 500, 500, 500, 486.5, 500 (9 of 10 solve).
        Huber loss at this learning rate lets Q diverge (as SB3 does at the same settings);
        160k steps ends between 110 and 440.
        """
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
    targets = [
        losses.q_learning_target(
            batch.reward, batch.terminated, next_target[:, lo:hi],
            None if next_online is None else next_online[:, lo:hi], config.gamma,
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


def make_train(config: DQNConfig, env: FunctionalEnv, env_params: Any = None) -> Trainer:
    """Build the pure functions of a DQN run on `env` (see `train.types.Trainer`)."""
    envs = EnvBatch(env, config.num_envs, env_params, config.max_resets_per_step)
    env_params = envs.env_params
    spec = envs.action_spec
    network = make_network(config, spec)
    tx = make_optimizer(config)
    n_sub = len(spec.nvec)

    def example_transition() -> Transition:
        obs = jnp.zeros((envs.obs_size,), jnp.float32)
        action = jnp.zeros((), jnp.int32) if spec.scalar else jnp.zeros((n_sub,), jnp.int32)
        mask = jnp.ones((spec.n_logits,), bool)
        flag = jnp.zeros((), bool)
        return Transition(obs, action, jnp.zeros(()), flag, flag, obs, mask, mask)

    def init(key: jax.Array) -> TrainerState:
        net_key, env_key, run_key = jax.random.split(key, 3)
        params = network.init(net_key, jnp.zeros((envs.obs_size,), jnp.float32))
        zero = jnp.zeros((), jnp.int32)
        return TrainerState(
            params=params, target_params=params, opt_state=tx.init(params),
            buffer=buffer_init(example_transition(), config.buffer_size), env=envs.reset(env_key),
            key=run_key, update_step=zero, env_steps=zero, grad_steps=zero,
        )

    def learn(carry: tuple, key: jax.Array) -> tuple[tuple, dict]:
        params, opt_state, target_params, buffer = carry
        batch = buffer_sample(key, buffer, config.batch_size)
        params, opt_state, metrics = update_from_batch(
            network, spec, config, tx, params, target_params, opt_state, batch
        )
        return (params, opt_state, target_params, buffer), metrics

    def update_once(state: TrainerState, _: Any = None) -> tuple[TrainerState, dict]:
        key, rollout_key, learn_key = jax.random.split(state.key, 3)

        def env_step(carry, key):
            batch, buffer, env_steps = carry
            act_key, step_key = jax.random.split(key)
            action, _ = policy_step(network, spec, state.params, batch.obs, batch.mask, act_key,
                                    behaviour_epsilon(config, env_steps))
            batch, transition, stats = envs.step(step_key, batch, action)
            buffer = buffer_add(buffer, transition)
            return (batch, buffer, env_steps + config.num_envs), stats

        (batch, buffer, env_steps), stats = jax.lax.scan(
            env_step, (state.env, state.buffer, state.env_steps),
            jax.random.split(rollout_key, config.train_freq),
        )
        learning = env_steps >= config.learning_starts

        def do_learn(args):
            carry, metrics = jax.lax.scan(
                learn, args, jax.random.split(learn_key, config.gradient_steps)
            )
            return carry, jax.tree.map(jnp.mean, metrics)

        def skip_learn(args):
            zero = jnp.zeros((), jnp.float32)
            return args, {"loss": zero, "q_mean": zero, "td_abs": zero}

        (params, opt_state, _, _), metrics = jax.lax.cond(
            learning, do_learn, skip_learn,
            (state.params, state.opt_state, state.target_params, buffer),
        )
        interval = config.target_update_interval
        crossed = (env_steps // interval) > (state.env_steps // interval)
        target_params = jax.tree.map(
            lambda new, old: jnp.where(learning & crossed, new, old),
            update_target(config, params, state.target_params), state.target_params,
        )
        state = state.replace(
            params=params, target_params=target_params, opt_state=opt_state, buffer=buffer,
            env=batch, key=key, update_step=state.update_step + 1, env_steps=env_steps,
            grad_steps=state.grad_steps + jnp.where(learning, config.gradient_steps, 0),
        )
        metrics = {
            **metrics, **episode_metrics(stats), "epsilon": behaviour_epsilon(config, env_steps),
            "env_steps": env_steps,
        }
        return state, metrics

    def update(state: TrainerState) -> tuple[TrainerState, dict]:
        return jax.lax.scan(update_once, state, None, length=config.updates_per_call)

    def train(key: jax.Array) -> tuple[TrainerState, dict]:
        return run_chunks(init(key), update, config.num_updates // config.updates_per_call)

    def act(params, obs, key, greedy: bool = True, mask=None) -> jax.Array:
        eps = 0.0 if greedy else config.exploration_final_eps
        return policy_step(network, spec, params, obs, mask, key, eps)[0]

    def evaluate(params, key, n_episodes: int) -> jax.Array:
        def policy(obs, mask):
            return policy_step(network, spec, params, obs, mask, key, 0.0)[0]

        return evaluate_policy(key, env, env_params, policy, n_episodes, config.eval_max_steps)

    return Trainer(
        config=config, env=env, env_params=env_params, init=init, update=update, train=train,
        act=act, evaluate=jax.jit(evaluate, static_argnums=2), num_updates=config.num_updates,
        network=network,
    )


__all__ = [
    "DQNConfig", "ReplayBuffer", "behaviour_epsilon", "dqn_loss", "dqn_targets", "epsilon_at",
    "make_train", "policy_step", "update_from_batch", "update_target",
]

"""Training a learner on a flat functional environment, the whole run one jittable function.

    trainer = make_train(PPOConfig.cartpole(), env, env_params)   # or a DQNConfig
    state, metrics = jax.jit(trainer.train)(jax.random.key(0))

One update steps every environment `config.rollout_steps` times with the learner's policy, then
hands the chunk to the learner's `update` (`train.algos.learner`): the same update a learning
node inside a tree gets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
from flax import struct

from train.algos.learner import Batch, LearnerState
from train.core import PyTree
from train.envs.batch import EnvBatch, EnvBatchState, evaluate_policy
from train.envs.contract import FunctionalEnv


@struct.dataclass
class TrainerState:
    """Everything a flat run needs to continue exactly: checkpoint this and resume from it."""

    world_fields: ClassVar[tuple[str, ...]] = ("env",)  # leaves leading with the env batch
    learner: LearnerState
    env: EnvBatchState
    key: jax.Array
    update_step: jax.Array  # updates done so far (one per rollout chunk)
    env_steps: jax.Array  # environment transitions collected, summed over the env batch

    @property
    def params(self) -> PyTree:
        return self.learner.params

    @property
    def target_params(self) -> PyTree:
        return self.learner.target_params

    @property
    def opt_state(self) -> PyTree:
        return self.learner.opt_state

    @property
    def buffer(self) -> PyTree:
        return self.learner.buffer

    @property
    def grad_steps(self) -> jax.Array:
        return self.learner.grad_steps


@dataclass(frozen=True)
class Trainer:
    """The pure functions of one configured run (all jittable; close over config and env).

    - `init(key) -> TrainerState`
    - `update(state) -> (state, metrics)`: `config.updates_per_call` updates as one `lax.scan`;
      every metric has a leading axis of that length.
    - `train(key) -> (state, metrics)`: the whole run; metrics have a leading axis `num_updates`.
    - `act(params, obs, key, greedy=True, mask=None) -> action` for any leading batch shape.
    - `evaluate(params, key, n_episodes) -> returns` (f32 (n_episodes,)), greedy.
    """

    config: Any
    env: Any
    env_params: Any
    init: Callable[[jax.Array], TrainerState]
    update: Callable[[TrainerState], tuple[TrainerState, dict]]
    train: Callable[[jax.Array], tuple[TrainerState, dict]]
    act: Callable[..., jax.Array]
    evaluate: Callable[[PyTree, jax.Array, int], jax.Array]
    num_updates: int
    network: Any = None
    learner: Any = None


def make_train(config: Any, env: FunctionalEnv, env_params: Any = None) -> Trainer:
    """Build the pure functions of a run of `config` (a DQNConfig or PPOConfig) on `env`."""
    envs = EnvBatch(env, config.num_envs, env_params, config.max_resets_per_step)
    env_params = envs.env_params
    learner = config.learner(envs.action_spec, envs.obs_size)
    steps = config.rollout_steps

    def init(key: jax.Array) -> TrainerState:
        net_key, env_key, run_key = jax.random.split(key, 3)
        zero = jnp.zeros((), jnp.int32)
        return TrainerState(learner.init(net_key), envs.reset(env_key), run_key, zero, zero)

    def update_once(state: TrainerState, _: Any = None) -> tuple[TrainerState, dict]:
        key, rollout_key, reset_key, update_key = jax.random.split(state.key, 4)

        def env_step(carry, xs):
            batch, env_steps = carry
            (act_key, step_key), resets = xs
            explore = learner.explore(state.learner, env_steps)
            action, extras = learner.act(learner.act_params(state.learner.params, explore),
                                         batch.obs, batch.mask, act_key)
            batch, transition, stats = envs.step(step_key, batch, action, resets)
            return (batch, env_steps + config.num_envs), (transition, extras, stats)

        # Every random draw the loop can do without the policy is made before it, vectorised:
        # the keys of each step and the worlds' fresh starts.
        keys = jax.random.split(rollout_key, (steps, 2))
        (batch, env_steps), (transition, extras, stats) = jax.lax.scan(
            env_step, (state.env, state.env_steps),
            ((keys[:, 0], keys[:, 1]), envs.draw_resets(reset_key, steps)))
        learner_state, metrics = learner.update(state.learner, Batch(transition, extras),
                                                update_key, state.env_steps, env_steps)
        state = TrainerState(learner_state, batch, key, state.update_step + 1, env_steps)
        return state, {**metrics, **episode_metrics(stats), "env_steps": env_steps}

    def update(state: TrainerState) -> tuple[TrainerState, dict]:
        return jax.lax.scan(update_once, state, None, length=config.updates_per_call)

    def train(key: jax.Array) -> tuple[TrainerState, dict]:
        return run_chunks(init(key), update, config.num_updates // config.updates_per_call)

    def act(params, obs, key, greedy: bool = True, mask=None) -> jax.Array:
        explore = 0.0 if greedy else learner.final_explore()
        return learner.act(learner.act_params(params, explore), obs, mask, key)[0]

    def evaluate(params, key, n_episodes: int) -> jax.Array:
        def policy(obs, mask):
            return learner.act(learner.act_params(params, 0.0), obs, mask, key)[0]

        return evaluate_policy(key, env, env_params, policy, n_episodes, config.eval_max_steps)

    return Trainer(
        config=config, env=env, env_params=env_params, init=init, update=update, train=train,
        act=act, evaluate=jax.jit(evaluate, static_argnums=2), num_updates=config.num_updates,
        network=learner.network, learner=learner,
    )


def episode_metrics(stats: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """Episodes finished in one update: count, mean return and length (0 where none ended)."""
    count = stats["done"].sum()
    denom = jnp.maximum(count, 1)
    return {
        "episodes": count.astype(jnp.int32),
        "episode_return": stats["episode_return"].sum() / denom,
        "episode_length": stats["episode_length"].sum() / denom,
    }


def run_chunks(state: TrainerState, update: Any, n_chunks: int) -> tuple[TrainerState, dict]:
    """`update` applied `n_chunks` times in a scan, metrics flattened to one axis of updates.

    The same function a caller would jit and call chunk by chunk, so both paths agree.
    """
    state, metrics = jax.lax.scan(lambda s, _: update(s), state, None, length=n_chunks)
    return state, jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), metrics)


__all__ = ["Trainer", "TrainerState", "episode_metrics", "make_train", "run_chunks"]

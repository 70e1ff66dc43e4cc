"""Evaluation of any tree (learned, manual, random): N missions run in parallel, each scored
with the same reward applied after every tick and summed over the mission (the thesis's
Tables 3-5: reward, health left and steps, each as max/min/mean).

Worlds are not reset: each of the `n_episodes` worlds plays one mission, its metrics recorded
when that mission ends (or at the time limit), and the loop stops when all have ended.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxbt.compile import CompiledTree
from train.envs.worlds import WorldEnv
from train.nodes.rewards import NodeTrace, RewardFn


class EvalResult(NamedTuple):
    """Per episode (n_episodes,): summed reward, health at the mission's end (NaN when the
    observation has no `health`), ticks taken, and whether the mission ended by an event."""

    reward: np.ndarray
    health: np.ndarray
    steps: np.ndarray
    terminated: np.ndarray

    def summary(self) -> dict[str, dict[str, float]]:
        """{"reward"|"health"|"steps": {"max", "min", "mean"}}, the thesis's table form."""
        return {name: {"max": float(np.max(v)), "min": float(np.min(v)),
                       "mean": float(np.mean(v))}
                for name, v in (("reward", self.reward), ("health", self.health),
                                ("steps", self.steps))}


class _Loop(NamedTuple):
    obs: Any
    world: Any
    tree_state: Any
    key: jax.Array
    done: jax.Array
    terminated: jax.Array
    reward: jax.Array
    steps: jax.Array
    health: jax.Array
    t: jax.Array


def _health(obs: Any) -> jax.Array:
    if "health" in obs:
        return jnp.asarray(obs["health"], jnp.float32)
    return jnp.full(jnp.shape(obs[next(iter(obs))])[:1], jnp.nan, jnp.float32)


def make_evaluator(tree: CompiledTree, env: WorldEnv, reward_fn: RewardFn, n_episodes: int,
                   max_steps: int | None = None, reset: Any = None):
    """A jitted `evaluate(params, key) -> (reward, health, steps, terminated)` (device arrays).
    `reset(key, n) -> (obs, world)` (batched) chooses the missions' first worlds (default
    `env.reset` per world), e.g. one enemy type per mission index."""
    if n_episodes < 1:
        raise ValueError(f"evaluate_tree: n_episodes must be >= 1, got {n_episodes}")
    limit = int(env.time_limit if max_steps is None else max_steps)
    if limit < 1:
        raise ValueError(f"evaluate_tree: max_steps must be >= 1, got {limit}")
    n = n_episodes
    tick = jax.vmap(tree.tick, in_axes=(None, 0, 0, 0))

    def body(params: Any, s: _Loop) -> _Loop:
        key, k_tick, k_step = jax.random.split(s.key, 3)
        out = tick(params, s.tree_state, s.obs, jax.random.split(k_tick, n))
        next_obs, world, _, term, trunc, _ = jax.vmap(env.step)(
            jax.random.split(k_step, n), s.world, out.command)
        root = NodeTrace(jnp.ones((n,), bool), out.status, jnp.zeros((n,), jnp.int32),
                         out.trace)
        r = jax.vmap(reward_fn)(s.obs, next_obs, root).astype(jnp.float32)
        live = ~s.done
        steps = s.steps + live.astype(jnp.int32)
        ended = live & (term | trunc | (steps >= limit))
        return _Loop(
            obs=next_obs, world=world, tree_state=out.state, key=key,
            done=s.done | ended, terminated=s.terminated | (live & term),
            reward=s.reward + jnp.where(live, r, 0.0), steps=steps,
            health=jnp.where(live, _health(next_obs), s.health), t=s.t + 1)

    @jax.jit
    def evaluate(params: Any, key: jax.Array):
        k_reset, k_run = jax.random.split(key)
        if reset is None:
            obs, world = jax.vmap(env.reset)(jax.random.split(k_reset, n))
        else:
            obs, world = reset(k_reset, n)
        tree_state = jax.vmap(lambda _: tree.init())(jnp.arange(n))
        f = jnp.zeros((n,), bool)
        s = _Loop(obs, world, tree_state, k_run, f, f, jnp.zeros((n,), jnp.float32),
                  jnp.zeros((n,), jnp.int32), _health(obs), jnp.zeros((), jnp.int32))
        s = jax.lax.while_loop(lambda s: (~s.done.all()) & (s.t < limit),
                               lambda s: body(params, s), s)
        return s.reward, s.health, s.steps, s.terminated

    return evaluate


Evaluate = Callable[[Any, jax.Array], tuple[jax.Array, ...]]
"""`make_evaluator`'s jitted `evaluate(params, key) -> (reward, health, steps, terminated)`."""


def shared_evaluators(env: WorldEnv, reward_fn: RewardFn, max_steps: int | None = None,
                      reset: Any = None) -> Callable[[CompiledTree, int], Evaluate]:
    """`get(tree, n_episodes)`: `make_evaluator` of a tree over n missions in `env`, built on
    the first call and returned again after, so a row's validation and its table, which play
    the same tree over as many missions, trace and compile one program."""
    built: dict[tuple[int, int], tuple[CompiledTree, Evaluate]] = {}

    def get(tree: CompiledTree, n_episodes: int) -> Evaluate:
        key = (id(tree), int(n_episodes))
        if key not in built:  # the tree is kept beside its program, so its id stays its own
            built[key] = tree, make_evaluator(tree, env, reward_fn, int(n_episodes), max_steps,
                                              reset)
        return built[key][1]
    return get


def evaluate_tree(tree: CompiledTree, params: Any, env: WorldEnv, reward_fn: RewardFn,
                  n_episodes: int, key: jax.Array, max_steps: int | None = None,
                  reset: Any = None) -> EvalResult:
    """Play `n_episodes` missions of `tree` (ticked with `params`) in `env`, in parallel.

    `reward_fn(obs, next_obs, root)` is applied after each tick (`root`: the root's NodeTrace)
    and summed per mission; missions are capped at `max_steps` (default the env's time limit).
    For a trained tree pass `trainer.tree` and `trainer.greedy_params(params)`.
    """
    evaluate = make_evaluator(tree, env, reward_fn, n_episodes, max_steps, reset)
    reward, health, steps, terminated = jax.device_get(evaluate(params, key))
    return EvalResult(np.asarray(reward, np.float64), np.asarray(health, np.float64),
                      np.asarray(steps, np.int64), np.asarray(terminated, bool))


def evaluate_learned(trainer: Any, params: Any, reward_fn: RewardFn, n_episodes: int,
                     key: jax.Array, max_steps: int | None = None) -> EvalResult:
    """Evaluate a trained tree greedily: `trainer` from `make_tree_trainer`, `params` the
    nodes' network parameters by name (e.g. `train_tree(...).params`)."""
    return evaluate_tree(trainer.tree, trainer.greedy_params(params), trainer.setup.env,
                         reward_fn, n_episodes, key, max_steps)


__all__ = ["EvalResult", "Evaluate", "evaluate_learned", "evaluate_tree", "make_evaluator",
           "shared_evaluators"]

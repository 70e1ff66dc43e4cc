"""gymnax environments in the functional contract (`train.envs.contract`)."""

from __future__ import annotations

from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np


def _gymnax_space_to_gymnasium(space: Any) -> gymnasium.spaces.Space:
    name = type(space).__name__
    if name == "Discrete":
        return gymnasium.spaces.Discrete(int(space.n))
    if name == "Box":
        low = np.broadcast_to(np.asarray(space.low, np.float32), space.shape)
        high = np.broadcast_to(np.asarray(space.high, np.float32), space.shape)
        return gymnasium.spaces.Box(low, high, shape=tuple(space.shape), dtype=np.float32)
    raise TypeError(f"gymnax space {name} has no gymnasium counterpart here")


class GymnaxEnv:
    """Adapts a gymnax 1.x environment: its step without gymnax's own auto-reset.

    gymnax 1.0.1's `step_env` reports natural termination only; truncation is its time limit,
    `is_truncated(state, params)`, reported here only when the episode did not also terminate.
    """

    def __init__(self, env: Any):
        self.env = env

    @property
    def default_params(self) -> Any:
        return self.env.default_params

    @property
    def name(self) -> str:
        return self.env.name

    def reset(self, key: jax.Array, params: Any) -> tuple[jax.Array, Any]:
        return self.env.reset_env(key, params)

    def step(self, key, state, action, params):
        obs, state, reward, terminated, info = self.env.step_env(key, state, action, params)
        terminated = jnp.asarray(terminated, bool)
        truncated = jnp.logical_and(self.env.is_truncated(state, params), ~terminated)
        return obs, state, jnp.asarray(reward, jnp.float32), terminated, truncated, dict(info)

    def observation_space(self, params: Any) -> gymnasium.spaces.Space:
        with jax.ensure_compile_time_eval():  # spaces are static even when asked inside a jit
            return _gymnax_space_to_gymnasium(self.env.observation_space(params))

    def action_space(self, params: Any) -> gymnasium.spaces.Space:
        with jax.ensure_compile_time_eval():
            return _gymnax_space_to_gymnasium(self.env.action_space(params))


def make_gymnax(name: str, **kwargs: Any) -> tuple[GymnaxEnv, Any]:
    """`gymnax.make(name)` wrapped in the functional protocol: returns (env, default params)."""
    import gymnax

    env, params = gymnax.make(name, **kwargs)
    return GymnaxEnv(env), params


__all__ = ["GymnaxEnv", "make_gymnax"]

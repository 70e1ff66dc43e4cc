"""Probe environments (after Andy Jones's RL debugging advice): each isolates one thing a learner
must get right and has values known in closed form.

| probe | episode | reward | what it checks |
|---|---|---|---|
| ConstantReward | 1 step, obs 1 | +1 | value learning at all: V = 1 |
| ObsReward | 1 step, obs +-1 at random | obs | value depends on obs: V(o) = o |
| TwoStep | 2 steps, obs -1 then 1 | 0 then +1 | discounting: V(-1) = gamma, V(1) = 1 |
| ActionReward | 1 step, obs 1, 2 actions | +1 for action 1, -1 for 0 | policy / Q(a) = [-1, 1] |
| ObsActionReward | 1 step, obs +-1, 2 actions | +1 if action matches obs | conditioning on obs |
| MaskedReward | 1 step, 3 actions, action 2 masked | [0, 0.5, 1] | masks: best allowed is 1 |
| MultiDiscreteReward | 1 step, actions (2, 3) | 0.5 [a0 = 1] + 0.5 [a1 = 2] | multi-discrete |
| Truncated | never terminates, truncated at 4 steps | +1 | bootstrapping: V = 1 / (1 - gamma) |

All are unbatched functional envs (see `train.envs`); parameters are unused (None). A constant
observation is 1, not 0: a zero input to a ReLU net with zero-initialised biases leaves only the
output bias trainable, which tests the optimiser's step size rather than the algorithm.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


@struct.dataclass
class ProbeState:
    t: jax.Array  # i32 step within the episode
    obs: jax.Array  # f32 (1,)


class _Probe:
    """Shared plumbing: a 1-D observation and a Discrete action space."""

    n_actions: int = 1
    default_params: Any = None

    def observation_space(self, params: Any = None) -> gymnasium.spaces.Box:
        return gymnasium.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def action_space(self, params: Any = None) -> gymnasium.spaces.Space:
        return gymnasium.spaces.Discrete(self.n_actions)

    def _start(self, obs: jax.Array) -> tuple[jax.Array, ProbeState]:
        obs = jnp.reshape(obs, (1,)).astype(jnp.float32)
        return obs, ProbeState(jnp.zeros((), jnp.int32), obs)

    def _end(self, state: ProbeState, reward: jax.Array):
        """A one-step episode ends: terminated, the observation unchanged."""
        t = state.t + 1
        return (state.obs, ProbeState(t, state.obs), jnp.asarray(reward, jnp.float32),
                jnp.asarray(True), jnp.asarray(False), {})


CONSTANT_OBS = 1.0


def _random_sign(key: jax.Array) -> jax.Array:
    return jnp.where(jax.random.bernoulli(key), 1.0, -1.0)


class ConstantReward(_Probe):
    def reset(self, key, params=None):
        return self._start(jnp.asarray(CONSTANT_OBS))

    def step(self, key, state, action, params=None):
        return self._end(state, 1.0)


class ObsReward(_Probe):
    def reset(self, key, params=None):
        return self._start(_random_sign(key))

    def step(self, key, state, action, params=None):
        return self._end(state, state.obs[0])


class TwoStep(_Probe):
    def reset(self, key, params=None):
        return self._start(-jnp.ones(()))

    def step(self, key, state, action, params=None):
        t = state.t + 1
        obs = jnp.ones((1,), jnp.float32)
        done = t >= 2
        reward = jnp.where(done, 1.0, 0.0)
        return obs, ProbeState(t, obs), reward, done, jnp.asarray(False), {}


class ActionReward(_Probe):
    n_actions = 2

    def reset(self, key, params=None):
        return self._start(jnp.asarray(CONSTANT_OBS))

    def step(self, key, state, action, params=None):
        return self._end(state, jnp.where(action == 1, 1.0, -1.0))


class ObsActionReward(_Probe):
    n_actions = 2

    def reset(self, key, params=None):
        return self._start(_random_sign(key))

    def step(self, key, state, action, params=None):
        wanted = (state.obs[0] > 0).astype(jnp.int32)
        return self._end(state, jnp.where(action == wanted, 1.0, -1.0))


class MaskedReward(_Probe):
    """Action 2 pays most but is never allowed; a correct learner settles on action 1."""

    n_actions = 3
    rewards = (0.0, 0.5, 1.0)

    def reset(self, key, params=None):
        return self._start(jnp.asarray(CONSTANT_OBS))

    def action_mask(self, state: ProbeState, params: Any = None) -> jax.Array:
        return jnp.array([True, True, False])

    def step(self, key, state, action, params=None):
        return self._end(state, jnp.asarray(self.rewards)[action])


class MultiDiscreteReward(_Probe):
    nvec = (2, 3)

    def action_space(self, params: Any = None) -> gymnasium.spaces.Space:
        return gymnasium.spaces.MultiDiscrete(list(self.nvec))

    def reset(self, key, params=None):
        return self._start(jnp.asarray(CONSTANT_OBS))

    def step(self, key, state, action, params=None):
        reward = 0.5 * (action[0] == 1) + 0.5 * (action[1] == 2)
        return self._end(state, reward)


class Truncated(_Probe):
    """Reward 1 forever, cut by a time limit the observation does not show."""

    limit = 4

    def reset(self, key, params=None):
        return self._start(jnp.asarray(CONSTANT_OBS))

    def step(self, key, state, action, params=None):
        t = state.t + 1
        return (state.obs, ProbeState(t, state.obs), jnp.ones((), jnp.float32),
                jnp.asarray(False), t >= self.limit, {})


ALL_PROBES = {
    cls.__name__: cls
    for cls in (ConstantReward, ObsReward, TwoStep, ActionReward, ObsActionReward, MaskedReward,
                MultiDiscreteReward, Truncated)
}

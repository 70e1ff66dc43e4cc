"""The functional environment protocol, a gymnax adapter and a vmapped auto-resetting batch.

An environment is unbatched and never resets itself:
`reset(key, params) -> (obs, state)`,
`step(key, state, action, params) -> (obs, state, reward, terminated, truncated, info)`,
`observation_space(params)` (gymnasium Box) and `action_space(params)` (Discrete or MultiDiscrete).
Action masks come from an optional `action_mask(state, params) -> bool[n_logits]` method, or from
`info["action_mask"]` after a step. `EnvBatch` vmaps an environment and resets finished worlds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

from train.types import EnvBatchState, Transition


class FunctionalEnv(Protocol):
    """What `train` needs of an environment (gymnax-1.x-like, but without auto-reset)."""

    def reset(self, key: jax.Array, params: Any) -> tuple[Any, Any]: ...

    def step(
        self, key: jax.Array, state: Any, action: jax.Array, params: Any
    ) -> tuple[Any, Any, jax.Array, jax.Array, jax.Array, dict]: ...

    def observation_space(self, params: Any) -> gymnasium.spaces.Space: ...

    def action_space(self, params: Any) -> gymnasium.spaces.Space: ...


@dataclass(frozen=True)
class ActionSpec:
    """Shape of a discrete action space: `nvec[i]` choices for sub-action i.

    A Discrete space has one sub-action and its actions are scalars; a MultiDiscrete space's
    actions have shape (len(nvec),). Logits and masks are flat: (sum(nvec),).
    """

    nvec: tuple[int, ...]
    scalar: bool

    @property
    def n_logits(self) -> int:
        return int(sum(self.nvec))

    @classmethod
    def from_space(cls, space: gymnasium.spaces.Space) -> ActionSpec:
        if isinstance(space, gymnasium.spaces.Discrete):
            if int(space.start) != 0:
                raise ValueError(f"action_space: Discrete start must be 0, got {space.start}")
            return cls(nvec=(int(space.n),), scalar=True)
        if isinstance(space, gymnasium.spaces.MultiDiscrete):
            nvec = np.asarray(space.nvec)
            if nvec.ndim != 1:
                raise ValueError(f"action_space: MultiDiscrete nvec must be 1-D, got {nvec.shape}")
            return cls(nvec=tuple(int(n) for n in nvec), scalar=False)
        raise TypeError(
            "action_space: expected gymnasium Discrete or MultiDiscrete, "
            f"got {type(space).__name__}"
        )


def obs_size(space: gymnasium.spaces.Space) -> int:
    """Flat size of a Box observation space (the learners read flat float vectors)."""
    if not isinstance(space, gymnasium.spaces.Box):
        raise TypeError(f"observation_space: expected gymnasium Box, got {type(space).__name__}")
    return int(np.prod(space.shape))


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


def _tree_select(pred: jax.Array, on_true: Any, on_false: Any) -> Any:
    """Per-world select over a batched pytree: `pred` has shape (n,)."""

    def pick(a, b):
        p = pred.reshape(pred.shape + (1,) * (a.ndim - pred.ndim))
        return jnp.where(p, a, b)

    return jax.tree.map(pick, on_true, on_false)


class EnvBatch:
    """`n_envs` copies of an environment stepped together, each reset when its episode ends.

    With `max_resets_per_step=None` every world computes a reset each step and finished ones keep
    it (cheap for small envs). With an int k, only finished worlds are reset, k at a time in a
    `lax.while_loop` (for environments whose reset is expensive).
    """

    def __init__(
        self,
        env: FunctionalEnv,
        n_envs: int,
        env_params: Any = None,
        max_resets_per_step: int | None = None,
    ):
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        if max_resets_per_step is not None and max_resets_per_step < 1:
            raise ValueError(f"max_resets_per_step must be >= 1, got {max_resets_per_step}")
        if env_params is None:
            env_params = getattr(env, "default_params", None)
        self.env = env
        self.n_envs = n_envs
        self.env_params = env_params
        self.max_resets_per_step = max_resets_per_step
        self.action_spec = ActionSpec.from_space(env.action_space(env_params))
        self.obs_size = obs_size(env.observation_space(env_params))

    def _mask(self, state: Any) -> jax.Array:
        if hasattr(self.env, "action_mask"):
            return jnp.asarray(self.env.action_mask(state, self.env_params), bool)
        return jnp.ones((self.action_spec.n_logits,), bool)

    def _reset_one(self, key: jax.Array) -> tuple[jax.Array, Any, jax.Array]:
        obs, state = self.env.reset(key, self.env_params)
        return jnp.asarray(obs, jnp.float32).reshape(-1), state, self._mask(state)

    def _step_one(self, key, state, action):
        obs, state, reward, terminated, truncated, info = self.env.step(
            key, state, action, self.env_params
        )
        mask = info["action_mask"] if "action_mask" in info else self._mask(state)
        obs = jnp.asarray(obs, jnp.float32).reshape(-1)
        return obs, state, jnp.asarray(reward, jnp.float32), terminated, truncated, mask

    def reset(self, key: jax.Array) -> EnvBatchState:
        obs, state, mask = jax.vmap(self._reset_one)(jax.random.split(key, self.n_envs))
        zeros = jnp.zeros((self.n_envs,), jnp.float32)
        return EnvBatchState(state, obs, mask, zeros, jnp.zeros((self.n_envs,), jnp.int32))

    def _reset_finished(self, key, done, state, obs, mask):
        if self.max_resets_per_step is None:
            new_obs, new_state, new_mask = jax.vmap(self._reset_one)(
                jax.random.split(key, self.n_envs)
            )
            return (
                _tree_select(done, new_state, state),
                _tree_select(done, new_obs, obs),
                _tree_select(done, new_mask, mask),
            )
        k = min(self.max_resets_per_step, self.n_envs)
        n = self.n_envs

        def body(carry):
            pending, state, obs, mask, key = carry
            key, sub = jax.random.split(key)
            idx = jnp.nonzero(pending, size=k, fill_value=n)[0]
            r_obs, r_state, r_mask = jax.vmap(self._reset_one)(jax.random.split(sub, k))

            def put(a, b):
                return a.at[idx].set(b, mode="drop")

            state = jax.tree.map(put, state, r_state)
            return pending.at[idx].set(False, mode="drop"), state, put(obs, r_obs), put(
                mask, r_mask
            ), key

        carry = jax.lax.while_loop(lambda c: jnp.any(c[0]), body, (done, state, obs, mask, key))
        return carry[1], carry[2], carry[3]

    def step(
        self, key: jax.Array, batch: EnvBatchState, action: jax.Array
    ) -> tuple[EnvBatchState, Transition, dict[str, jax.Array]]:
        """Step every world; returns the new batch, the transition and finished-episode stats.

        The stats dict has `done` (bool (n,)), `episode_return` and `episode_length` (the finished
        episode's totals where done, 0 elsewhere).
        """
        step_key, reset_key = jax.random.split(key)
        next_obs, state, reward, terminated, truncated, next_mask = jax.vmap(self._step_one)(
            jax.random.split(step_key, self.n_envs), batch.env_state, action
        )
        terminated = jnp.asarray(terminated, bool)
        truncated = jnp.asarray(truncated, bool)
        done = terminated | truncated
        transition = Transition(
            obs=batch.obs,
            action=action,
            reward=reward,
            terminated=terminated,
            truncated=truncated,
            next_obs=next_obs,
            mask=batch.mask,
            next_mask=next_mask,
        )
        ep_return = batch.episode_return + reward
        ep_length = batch.episode_length + 1
        stats = {
            "done": done,
            "episode_return": jnp.where(done, ep_return, 0.0),
            "episode_length": jnp.where(done, ep_length, 0),
        }
        state, obs, mask = self._reset_finished(reset_key, done, state, next_obs, next_mask)
        new_batch = EnvBatchState(
            env_state=state,
            obs=obs,
            mask=mask,
            episode_return=jnp.where(done, 0.0, ep_return),
            episode_length=jnp.where(done, 0, ep_length),
        )
        return new_batch, transition, stats


def evaluate_policy(
    key: jax.Array,
    env: FunctionalEnv,
    env_params: Any,
    policy: Any,
    n_episodes: int,
    max_steps: int = 100_000,
) -> jax.Array:
    """Returns of `n_episodes` episodes run side by side, one per world, with `policy(obs, mask)`.

    Each world runs exactly one episode (no reset); a world stops counting reward when it ends.
    """
    batch = EnvBatch(env, n_episodes, env_params)
    reset_key, run_key = jax.random.split(key)
    obs, state, mask = jax.vmap(batch._reset_one)(jax.random.split(reset_key, n_episodes))

    def cond(carry):
        _, _, _, _, alive, t, _ = carry
        return jnp.any(alive) & (t < max_steps)

    def body(carry):
        obs, state, mask, total, alive, t, key = carry
        key, sub = jax.random.split(key)
        action = policy(obs, mask)
        obs, state, reward, term, trunc, mask = jax.vmap(batch._step_one)(
            jax.random.split(sub, n_episodes), state, action
        )
        total = total + jnp.where(alive, reward, 0.0)
        alive = alive & ~(jnp.asarray(term, bool) | jnp.asarray(trunc, bool))
        return obs, state, mask, total, alive, t + 1, key

    init = (obs, state, mask, jnp.zeros((n_episodes,)), jnp.ones((n_episodes,), bool), 0, run_key)
    return jax.lax.while_loop(cond, body, init)[3]

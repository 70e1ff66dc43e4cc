"""A vmapped batch of functional environments that resets finished ones, and a greedy evaluator."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from train.core import ActionSpec, PyTree, Transition, obs_size
from train.envs.contract import FunctionalEnv


@struct.dataclass
class EnvBatchState:
    """A vmapped batch of environments plus the running statistics of their current episodes."""

    env_state: PyTree
    obs: jax.Array
    mask: jax.Array
    episode_return: jax.Array  # f32 (n_envs,) return so far of each running episode
    episode_length: jax.Array  # i32 (n_envs,)


def tree_select(pred: jax.Array, on_true: Any, on_false: Any) -> Any:
    """Per-world select over a batched pytree: `pred` has shape (n,)."""

    def pick(a, b):
        p = pred.reshape(pred.shape + (1,) * (a.ndim - pred.ndim))
        return jnp.where(p, a, b)

    return jax.tree.map(pick, on_true, on_false)


class EnvBatch:
    """`n_envs` copies of an environment stepped together, each reset when its episode ends.

    With `max_resets_per_step=None` every world has a fresh start ready each step and finished
    ones take it (cheap for small envs); a rollout can draw all of its fresh starts at once
    before it runs (`draw_resets`), one vectorised draw instead of one per step. With an int k,
    only finished worlds are reset, k at a time in a `lax.while_loop` (for environments whose
    reset is expensive).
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

    def draw_resets(self, key: jax.Array, steps: int) -> tuple[jax.Array, Any, jax.Array] | None:
        """Fresh starts for `steps` steps of every world, (obs, state, mask) with leading axes
        (steps, n_envs), drawn together; pass step t's slice to `step`. None when worlds reset
        only as they finish (`max_resets_per_step`): those resets stay inside the step.

        The random draws of a rollout's resets are then one vectorised call outside its loop,
        not three small ones (two key splits and the reset's own draw) inside every step."""
        if self.max_resets_per_step is not None:
            return None
        keys = jax.random.split(key, (steps, self.n_envs))
        return jax.vmap(jax.vmap(self._reset_one))(keys)

    def _reset_finished(self, key, done, state, obs, mask, resets=None):
        if self.max_resets_per_step is None:
            if resets is None:
                resets = jax.vmap(self._reset_one)(jax.random.split(key, self.n_envs))
            new_obs, new_state, new_mask = resets
            return (
                tree_select(done, new_state, state),
                tree_select(done, new_obs, obs),
                tree_select(done, new_mask, mask),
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
        self, key: jax.Array, batch: EnvBatchState, action: jax.Array,
        resets: tuple[jax.Array, Any, jax.Array] | None = None,
    ) -> tuple[EnvBatchState, Transition, dict[str, jax.Array]]:
        """Step every world; returns the new batch, the transition and finished-episode stats.

        `resets`: this step's fresh starts (one step of `draw_resets`), taken by the worlds that
        finish; None draws them here from `key`. The stats dict has `done` (bool (n,)),
        `episode_return` and `episode_length` (the finished episode's totals where done, 0
        elsewhere).
        """
        if resets is None:
            step_key, reset_key = jax.random.split(key)
        else:
            step_key, reset_key = key, None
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
        state, obs, mask = self._reset_finished(reset_key, done, state, next_obs, next_mask,
                                                resets)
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


__all__ = ["EnvBatch", "EnvBatchState", "evaluate_policy", "tree_select"]

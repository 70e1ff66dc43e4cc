"""`SimEnv` behind other libraries' environment APIs.

- `BraxEnv`: a `brax.envs.base.Env` (reset(rng) -> State, step(state, action) -> State), for
  brax's training wrappers (VmapWrapper, EpisodeWrapper, AutoResetWrapper) and trainers.
- `SimVectorEnv`: a `gymnasium.vector.VectorEnv`, numpy in and numpy out, stepping a batch of worlds
  with one jitted vmapped call that also resets the finished worlds from a pool of worlds generated
  ahead (no world is generated during stepping).
- `SimGymEnv`: one world as a `gymnasium.Env` (what Stable-Baselines3 and gymnasium's checker
  drive).
"""

from __future__ import annotations

import functools
from functools import partial
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode

import sims
from sims.env import SimEnv, jit_reset, jit_step
from sims.pool import select_worlds
from sims.state import Params


class InvalidActionError(ValueError):
    """Actions outside the adapter's declared action space."""


def _as_key(rng: jax.Array) -> jax.Array:
    """A typed key from a typed key or a legacy uint32 key (brax's wrappers use the latter)."""
    if jax.dtypes.issubdtype(rng.dtype, jax.dtypes.prng_key):
        return rng
    return jax.random.wrap_key_data(jnp.asarray(rng, jnp.uint32))


# ----------------------------------------------------------------------------- brax
# brax is imported on first use of BraxEnv / BraxState only: importing it prints "Failed to
# import warp" lines from its optional back ends, and most users of sims never need it.
@functools.cache
def _brax_classes() -> tuple[type, type]:
    from brax.envs.base import Env as _BraxEnvBase
    from brax.envs.base import State as BraxState

    class BraxEnv(_BraxEnvBase):
        """A SimEnv as a brax `Env`. `pipeline_state` is the world; the step key rides in
        `info["rng"]`. A Discrete action set takes either an integer action or a float vector of
        `action_size` scores (argmax picks the action, so a policy's logits or a one-hot work).
        `done` is 1.0 when the mission ended (terminated or truncated); `info["time_limit"]` tells
        the time-limit endings apart."""

        def __init__(self, env: SimEnv | str = "skeleton_arena", params: Params | None = None):
            self.env = SimEnv(env) if isinstance(env, str) else env
            self.params = self.env.default_params if params is None else params
            space = self.env.action_space(self.params)
            if not isinstance(space, gymnasium.spaces.Discrete):
                raise TypeError(f"BraxEnv: needs a Discrete action set, got {type(space).__name__}")
            self._n_actions = int(space.n)
            self._obs_size = int(np.prod(self.env.observation_space(self.params).shape))

        def reset(self, rng: jax.Array) -> BraxState:
            key, rng = jax.random.split(_as_key(rng))
            obs, world = self.env.reset(key, self.params)
            zero = jnp.zeros((), jnp.float32)
            metrics = {"damage_dealt": zero, "damage_taken": zero}
            info = {"rng": rng, "time_limit": zero}
            return BraxState(
                pipeline_state=world, obs=obs, reward=zero, done=zero, metrics=metrics, info=info
            )

        def _action_index(self, action: jax.Array) -> jax.Array:
            action = jnp.asarray(action)
            if action.ndim == 0:
                return action.astype(jnp.int32)
            if action.shape != (self._n_actions,):
                raise InvalidActionError(
                    f"BraxEnv.step: action must be an index or a vector of {self._n_actions} "
                    f"scores, got shape {action.shape}"
                )
            return jnp.argmax(action).astype(jnp.int32)

        def step(self, state: BraxState, action: jax.Array) -> BraxState:
            rng, key = jax.random.split(state.info["rng"])
            obs, world, reward, terminated, truncated, info = self.env.step(
                key, state.pipeline_state, self._action_index(action), self.params
            )
            metrics = {
                "damage_dealt": info["damage_dealt"].astype(jnp.float32),
                "damage_taken": info["damage_taken"].astype(jnp.float32),
            }
            new_info = {**state.info, "rng": rng, "time_limit": truncated.astype(jnp.float32)}
            return state.replace(
                pipeline_state=world,
                obs=obs,
                reward=reward,
                done=(terminated | truncated).astype(jnp.float32),
                metrics=metrics,
                info=new_info,
            )

        @property
        def observation_size(self) -> int:
            return self._obs_size

        @property
        def action_size(self) -> int:
            return self._n_actions

        @property
        def backend(self) -> str:
            return "sims"

    return BraxEnv, BraxState


def __getattr__(name: str) -> Any:
    if name in ("BraxEnv", "BraxState"):
        return dict(zip(("BraxEnv", "BraxState"), _brax_classes(), strict=True))[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ----------------------------------------------------------------------------- batched core
# Module-level jitted functions with the env static (hashed by identity), so every adapter over
# the same SimEnv and batch size shares one compilation.
def _replace_finished(env: SimEnv, key: jax.Array, worlds: Any, pool: Any) -> Any:
    """Worlds whose mission is over replaced from the pool (`sims.reset_done`: the mob rotation
    kept, a fresh key each); skipped when no world is over."""

    def replace(worlds):
        return sims.reset_done(worlds, pool, key, env.static.n_mob_types)

    return jax.lax.cond(jnp.any(worlds.mission_over), replace, lambda w: w, worlds)


@partial(jax.jit, static_argnames=("env", "num_envs", "pool_size"))
def batch_reset(
    env: SimEnv, key: jax.Array, params: Params, num_envs: int, pool_size: int
) -> tuple[tuple[Any, Any, jax.Array], jax.Array]:
    """A pool of `pool_size` worlds (`sims.make_pool`) and `num_envs` worlds drawn from it:
    returns ((worlds, pool, key), observations)."""
    k_pool, k_pick, k_next = jax.random.split(key, 3)
    pool = sims.make_pool(k_pool, params, env.static, pool_size)
    idx = jax.random.randint(k_pick, (num_envs,), 0, pool_size)
    worlds = jax.tree.map(lambda a: a[idx], pool)
    worlds = worlds.replace(key=jax.random.split(k_pick, num_envs))
    obs = jax.vmap(env.observe, in_axes=(0, None))(worlds, params)
    return (worlds, pool, k_next), obs


@partial(jax.jit, static_argnames=("env",))
def batch_step(
    env: SimEnv,
    carry: Any,
    actions: jax.Array,
    params: Params,
    reset_mask: jax.Array,
    same_step: jax.Array,
):
    """Step a batch with auto-reset. Next-step mode (`same_step` False): the worlds in
    `reset_mask` (done last step, so frozen) are replaced and report their first observation,
    reward 0, not done; the rest step. Same-step mode: every world steps, those that end are
    replaced at once. Returns (carry, (obs, reward, terminated, truncated, final_obs, info)),
    where final_obs is every world's observation after its step, before any replacement."""
    worlds, pool, key = carry
    n = actions.shape[0]
    key, k_step, k_reset = jax.random.split(key, 3)
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))
    obs, stepped, reward, term, trunc, info = step(
        jax.random.split(k_step, n), worlds, actions, params
    )
    replaced = jnp.where(same_step, term | trunc, reset_mask)
    fresh = _replace_finished(
        env, k_reset, select_worlds(jnp.broadcast_to(same_step, (n,)), stepped, worlds), pool
    )
    new = select_worlds(replaced, fresh, stepped)
    blank = replaced & ~same_step
    out_obs = select_worlds(replaced, jax.vmap(env.observe, in_axes=(0, None))(new, params), obs)
    out = (out_obs, jnp.where(blank, 0.0, reward), term & ~blank, trunc & ~blank, obs, info)
    return (new, pool, key), out


def _check_actions(actions: Any, space: gymnasium.spaces.Space, n: int) -> np.ndarray:
    """The actions as an int array of the batch's shape; InvalidActionError names a culprit."""
    arr = np.asarray(actions)
    single = space.shape  # () for Discrete, (k,) for MultiDiscrete
    want = (n, *single)
    if arr.shape != want:
        raise InvalidActionError(f"actions must have shape {want} for {space}, got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        if np.issubdtype(arr.dtype, np.floating) and np.all(np.mod(arr, 1) == 0):
            arr = arr.astype(np.int64)
        else:
            raise InvalidActionError(f"actions must be integers for {space}, got dtype {arr.dtype}")
    if isinstance(space, gymnasium.spaces.Discrete):
        lo, hi = int(space.start), int(space.start + space.n)
        bad = np.flatnonzero((arr < lo) | (arr >= hi))
    else:
        nvec = np.asarray(space.nvec)
        bad = np.flatnonzero(np.any((arr < 0) | (arr >= nvec), axis=-1))
    if bad.size:
        i = int(bad[0])
        raise InvalidActionError(f"action {arr[i].tolist()} of env {i} is outside {space}")
    return arr.astype(np.int32)


# ----------------------------------------------------------------------------- gymnasium
class SimVectorEnv(gymnasium.vector.VectorEnv):
    """`num_envs` worlds of a SimEnv as a gymnasium VectorEnv (numpy in, numpy out).

    Finished worlds are replaced by worlds drawn from a pool of `pool_size` worlds generated at
    `reset` (each drawn world gets a fresh key, so its mobs and arrows play out differently).
    `autoreset_mode` NEXT_STEP (gymnasium's default) replaces a world on the step after it ended,
    ignoring that step's action; SAME_STEP replaces it at once and puts the last observation in
    `infos["final_obs"]` (with its mask `infos["_final_obs"]`).
    """

    def __init__(
        self,
        env: SimEnv | str = "skeleton_arena",
        num_envs: int = 8,
        params: Params | None = None,
        pool_size: int | None = None,
        autoreset_mode: AutoresetMode = AutoresetMode.NEXT_STEP,
    ):
        if num_envs < 1:
            raise ValueError(f"SimVectorEnv: num_envs must be >= 1, got {num_envs}")
        if autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(
                f"SimVectorEnv: autoreset_mode must be NEXT_STEP or SAME_STEP, got {autoreset_mode}"
            )
        pool_size = max(num_envs, 64) if pool_size is None else pool_size
        if pool_size < 1:
            raise ValueError(f"SimVectorEnv: pool_size must be >= 1, got {pool_size}")
        self.env = SimEnv(env) if isinstance(env, str) else env
        self.params = self.env.default_params if params is None else params
        self.num_envs = num_envs
        self.single_observation_space = self.env.observation_space(self.params)
        self.single_action_space = self.env.action_space(self.params)
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, num_envs
        )
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self.metadata = {"autoreset_mode": autoreset_mode, "render_modes": []}
        self.pool_size = pool_size
        self._carry = None
        self._needs_reset = np.zeros(num_envs, bool)

    @property
    def worlds(self) -> Any:
        """The batch of worlds now (a World pytree with a leading axis of num_envs)."""
        if self._carry is None:
            raise RuntimeError("SimVectorEnv: call reset() first")
        return self._carry[0]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if options:
            raise ValueError(f"SimVectorEnv.reset: no options are supported, got {sorted(options)}")
        key = jax.random.key(int(self.np_random.integers(0, 2**31 - 1)))
        self._carry, obs = batch_reset(self.env, key, self.params, self.num_envs, self.pool_size)
        self._needs_reset[:] = False
        return np.asarray(obs), {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        if self._carry is None:
            raise RuntimeError("SimVectorEnv: call reset() before step()")
        acts = _check_actions(actions, self.single_action_space, self.num_envs)
        same = self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
        self._carry, out = batch_step(
            self.env,
            self._carry,
            jnp.asarray(acts),
            self.params,
            jnp.asarray(self._needs_reset),
            jnp.asarray(same),
        )
        obs, reward, term, trunc, final_obs, info = jax.device_get(out)
        term, trunc = np.asarray(term), np.asarray(trunc)
        done = term | trunc
        infos: dict[str, Any] = {k: np.asarray(v) for k, v in info.items()}
        if same:
            if done.any():
                infos["final_obs"] = np.where(done[:, None], final_obs, 0.0).astype(np.float32)
                infos["_final_obs"] = done
        else:
            self._needs_reset = done
        return (
            np.asarray(obs),
            np.asarray(reward, np.float64).astype(np.float32),
            term,
            trunc,
            infos,
        )


class SimGymEnv(gymnasium.Env):
    """One world of a SimEnv as a gymnasium Env (num_envs = 1, no auto-reset). `render()` returns
    the top-down map (render_mode 'rgb_array')."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        env: SimEnv | str = "skeleton_arena",
        params: Params | None = None,
        render_mode: str | None = None,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(
                f"SimGymEnv: render_mode must be None or 'rgb_array', got {render_mode!r}"
            )
        self.env = SimEnv(env) if isinstance(env, str) else env
        self.params = self.env.default_params if params is None else params
        self.observation_space = self.env.observation_space(self.params)
        self.action_space = self.env.action_space(self.params)
        self.render_mode = render_mode
        self._world = None
        self._key = None

    @property
    def world(self) -> Any:
        return self._world

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if options:
            raise ValueError(f"SimGymEnv.reset: no options are supported, got {sorted(options)}")
        key = jax.random.key(int(self.np_random.integers(0, 2**31 - 1)))
        k_reset, self._key = jax.random.split(key)
        obs, self._world = jit_reset(self.env, k_reset, self.params)
        return np.asarray(obs), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._world is None:
            raise RuntimeError("SimGymEnv: call reset() before step()")
        act = _check_actions(np.asarray(action)[None], self.action_space, 1)[0]
        self._key, k_step = jax.random.split(self._key)
        obs, self._world, reward, term, trunc, info = jit_step(
            self.env, k_step, self._world, act, self.params
        )
        info = {k: np.asarray(v).item() for k, v in jax.device_get(info).items()}
        return np.asarray(obs), float(reward), bool(term), bool(trunc), info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or self._world is None:
            return None
        from sims.render import map_image

        return map_image(self._world)

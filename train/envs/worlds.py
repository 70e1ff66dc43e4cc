"""Worlds a tree acts in: the functional contract (`train.envs.contract`) with an observation dict
for the tree to read, a command dict as the action, and finished worlds reset from a pool.

A world env is unbatched and never resets itself:
- `reset(key, params=None) -> (obs, state)`, `step(key, state, command, params=None) -> (obs,
  state, reward, terminated, truncated, info)` (terminated: the mission ended by an event;
  truncated: by the time limit; reward 0: a tree's rewards belong to its learning nodes;
  params None: the world's own);
- `command`: the command template (every field at its "no change" value), `time_limit`: the
  longest mission in ticks (evaluation stops there);
- `make_pool(key, size)` and `reset_done(key, pool, obs, state, done)` (batched): finished worlds
  are replaced by worlds generated ahead, so no world is generated inside the training loop.

`SimWorlds` is the simulator (`sims`); `FunctionalWorlds` wraps any pair of pure functions.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from sims.pool import fresh_keys, replace_finished, rotation_pick

Obs = dict[str, jax.Array]


class Pool(NamedTuple):
    """Worlds generated ahead (leading axis = pool size) with their first observations."""

    obs: Obs
    state: Any


class WorldEnv:
    """Shared pool logic; subclasses provide `reset`, `step`, `command` and `time_limit`."""

    command: Mapping[str, jax.Array]
    time_limit: int

    def reset(self, key: jax.Array, params: Any = None) -> tuple[Obs, Any]:
        raise NotImplementedError

    def step(self, key: jax.Array, state: Any, command: Mapping[str, jax.Array],
             params: Any = None) -> tuple[Obs, Any, jax.Array, jax.Array, jax.Array, dict]:
        raise NotImplementedError

    @property
    def default_params(self) -> Any:
        return None

    def make_pool(self, key: jax.Array, size: int, chunk: int = 64) -> Pool:
        """`size` fresh worlds, generated in chunks (vmapped generation slows with batch size)."""
        if size < 1:
            raise ValueError(f"pool size must be >= 1, got {size}")
        obs, state = jax.lax.map(self.reset, jax.random.split(key, size),
                                 batch_size=min(chunk, size))
        return Pool(obs, state)

    def reset_done(self, key: jax.Array, pool: Pool, obs: Obs, state: Any, done: jax.Array
                   ) -> tuple[Obs, Any]:
        """Replace each finished world (batched `done`) by a pool world picked at random."""
        size = jax.tree.leaves(pool.state)[0].shape[0]
        pick = jax.random.randint(key, done.shape, 0, size)
        return replace_finished(done, pick, (pool.obs, pool.state), (obs, state))

    def example_obs(self) -> Obs:
        """Zeros shaped like one world's observation (for compiling a tree against it)."""
        shapes = jax.eval_shape(lambda k: self.reset(k)[0], jax.random.key(0))
        return {k: jnp.zeros(s.shape, s.dtype) for k, s in shapes.items()}


@dataclass(frozen=True, eq=False)
class FunctionalWorlds(WorldEnv):
    """Any world given as pure functions: `reset_fn(key) -> (obs, state)` and
    `step_fn(key, state, command) -> (obs, state, terminated, truncated)`."""

    reset_fn: Callable[[jax.Array], tuple[Obs, Any]]
    step_fn: Callable[..., tuple[Obs, Any, jax.Array, jax.Array]]
    command: Mapping[str, jax.Array]
    time_limit: int = 1000

    def __post_init__(self) -> None:
        if not callable(self.reset_fn) or not callable(self.step_fn):
            raise TypeError("FunctionalWorlds: reset_fn and step_fn must be callable")
        if not isinstance(self.command, Mapping) or not self.command:
            raise TypeError("FunctionalWorlds: command must be a non-empty dict template")
        if int(self.time_limit) < 1:
            raise ValueError(f"FunctionalWorlds: time_limit must be >= 1, got {self.time_limit}")
        object.__setattr__(self, "command", {k: jnp.asarray(v) for k, v in self.command.items()})

    def reset(self, key: jax.Array, params: Any = None) -> tuple[Obs, Any]:
        obs, state = self.reset_fn(key)
        return dict(obs), state

    def step(self, key, state, command, params=None):
        obs, state, terminated, truncated = self.step_fn(key, state, command)
        return (dict(obs), state, jnp.zeros((), jnp.float32), jnp.asarray(terminated, bool),
                jnp.asarray(truncated, bool), {})


@dataclass(frozen=True, eq=False)
class SimWorlds(WorldEnv):
    """One scenario of the simulator. `scenario` is a name (`sims.SCENARIOS`, with keyword
    overrides in `overrides`) or a `(params, static)` pair from `sims.make_scenario`.
    `observe(world, params) -> dict` is what trees read (default `sims.observe`; e.g.
    `sims.house.observe` adds the house-building keys)."""

    scenario: str | tuple[Any, Any] = "skeleton_arena"
    overrides: Mapping[str, Any] = field(default_factory=dict)
    checked: bool = True  # commands checked by field and non-finite values neutralised
    # (`sims.checked`); the check costs about nothing, False skips it
    observe: Callable[[Any, Any], Obs] | None = None
    params: Any = field(init=False, repr=False)
    static: Any = field(init=False, repr=False)
    command: Mapping[str, jax.Array] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        import sims

        if isinstance(self.scenario, str):
            params, static = sims.make_scenario(self.scenario, **dict(self.overrides))
        elif isinstance(self.scenario, tuple) and len(self.scenario) == 2:
            if self.overrides:
                raise ValueError("SimWorlds: overrides apply to a scenario given by name")
            params, static = self.scenario
        else:
            raise TypeError("SimWorlds: scenario must be a name or a (params, static) pair, "
                            f"got {type(self.scenario).__name__}")
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "static", static)
        object.__setattr__(self, "command", sims.commands.noop())

    @property
    def time_limit(self) -> int:  # type: ignore[override]
        return int(self.params.time_limit)

    @property
    def default_params(self) -> Any:
        return self.params

    def observation(self, world: Any, params: Any) -> Obs:
        """The observation dict of a world (`observe`, default `sims.observe`)."""
        import sims

        return (self.observe or sims.observe)(world, params)

    def reset(self, key: jax.Array, params: Any = None) -> tuple[Obs, Any]:
        import sims

        params = self.params if params is None else params
        world = sims.reset(key, params, self.static)
        return self.observation(world, params), world

    def step(self, key, state, command, params=None):
        import sims
        from sims.env import end_flags

        del key  # the world carries its own key
        params = self.params if params is None else params
        world = sims.step(state, dict(command), params, checked=self.checked)
        terminated, truncated = end_flags(world, params)
        return (self.observation(world, params), world, jnp.zeros((), jnp.float32), terminated,
                truncated, {})

    def make_pool(self, key: jax.Array, size: int, chunk: int = 64) -> Pool:
        import sims

        worlds = sims.make_pool(key, self.params, self.static, size, chunk)
        obs = jax.vmap(self.observation, in_axes=(0, None))(worlds, self.params)
        return Pool(obs, worlds)

    def reset_done(self, key, pool, obs, state, done):
        """As `sims.reset_done` (the mob rotation carries on: the next world's enemy type follows
        the finished one's), with the pool worlds' observations gathered, not recomputed, and
        each drawn world given a fresh key (`sims.pool.fresh_keys`)."""
        k_pick, k_world = jax.random.split(key)
        pick = rotation_pick(k_pick, state.mission, pool.state.mission.shape[0],
                             int(self.static.n_mob_types))
        obs, new_state = replace_finished(done, pick, (pool.obs, pool.state), (obs, state))
        new_state = fresh_keys(k_world, done, new_state)
        return obs, new_state.replace(mission=jnp.where(done, state.mission + 1, state.mission))


__all__ = ["FunctionalWorlds", "Pool", "SimWorlds", "WorldEnv"]

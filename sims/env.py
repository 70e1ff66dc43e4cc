"""A functional (gymnax-1.x-like, unbatched) RL environment over one scenario of the simulator.

    env = SimEnv("skeleton_arena")
    obs, state = env.reset(key, env.default_params)
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)

The state is the scenario's `World`; `params` are its traced `sims.state.Params`. The env never
resets itself (`train.envs.EnvBatch` and the adapters in `sims.adapters` do). An env is three
choices, each a frozen value:
- an action set (`DiscreteActions` / `MultiDiscreteActions`) turning an action into a command dict;
  the default is Experiment 1's Discrete(9), `FIGHT_ACTIONS`;
- an observation (`VectorObservation`) flattening the observation dict into a float32 vector with
  declared bounds; the default is `FIGHT_OBSERVATION` (documented below);
- a reward function of the observation dict after the step; the default is Table 2, `fight_reward`
  (its weights, `FightRewardWeights`, are the one definition `train.thesis.rewards` uses too).

The thesis's observation and action sets (Tables 1 and 3) live in `train.thesis.spaces`.

terminated: the mission ended by an event (the enemy's death, the agent's death, the house built);
truncated: it ended at the time limit (`params.time_limit` ticks) without such an event.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

import sims
from sims import commands, constants
from sims.commands import Command
from sims.state import Params, StaticParams, World

Obs = dict[str, jax.Array]


class ActionError(ValueError):
    """An action set, or an action given to it, that cannot work."""


# ----------------------------------------------------------------------------- action sets
def _stack_commands(cmds: Sequence[Command]) -> Command:
    return {k: jnp.stack([c[k] for c in cmds]) for k in commands.FIELDS}


@dataclass(frozen=True, eq=False)
class DiscreteActions:
    """Discrete(n): action i is the i-th named command (a full command dict, see sims.commands)."""

    names: tuple[str, ...]
    table: Command  # every field stacked over the n actions

    @classmethod
    def of(cls, named: Sequence[tuple[str, Command]]) -> DiscreteActions:
        if not named:
            raise ActionError("DiscreteActions: needs at least one (name, command)")
        for name, cmd in named:
            try:
                commands.validate(cmd)
            except TypeError as err:
                raise ActionError(f"DiscreteActions: action {name!r}: {err}") from err
        return cls(tuple(n for n, _ in named), _stack_commands([c for _, c in named]))

    def space(self) -> gymnasium.spaces.Discrete:
        return gymnasium.spaces.Discrete(len(self.names))

    def command(self, action: jax.Array) -> Command:
        """The command of a (traced) action index; indices are clipped into range."""
        a = jnp.clip(jnp.asarray(action, jnp.int32).reshape(()), 0, len(self.names) - 1)
        return {k: v[a] for k, v in self.table.items()}


@dataclass(frozen=True, eq=False)
class MultiDiscreteActions:
    """MultiDiscrete(nvec): one choice per dimension; the chosen partial commands compose left to
    right (a later dimension's written fields win), as actions composing in a tree tick do."""

    names: tuple[tuple[str, ...], ...]
    parts: tuple[dict[str, jax.Array], ...]  # per dimension: written fields stacked over choices
    written: tuple[dict[str, jax.Array], ...]  # per dimension: bool per choice, field was written

    @classmethod
    def of(cls, dims: Sequence[Sequence[tuple[str, dict[str, object]]]]) -> MultiDiscreteActions:
        if not dims or any(len(d) == 0 for d in dims):
            raise ActionError("MultiDiscreteActions: every dimension needs at least one choice")
        noop = commands.noop()
        names, parts, written = [], [], []
        for i, dim in enumerate(dims):
            for name, fields in dim:
                unknown = set(fields) - set(commands.FIELDS)
                if unknown:
                    raise ActionError(
                        f"MultiDiscreteActions: dimension {i} choice {name!r} writes unknown "
                        f"command field(s) {sorted(unknown)}"
                    )
            names.append(tuple(n for n, _ in dim))
            keys = sorted({k for _, f in dim for k in f})
            parts.append(
                {
                    k: jnp.stack([jnp.asarray(f.get(k, noop[k]), noop[k].dtype) for _, f in dim])
                    for k in keys
                }
            )
            written.append({k: jnp.asarray([k in f for _, f in dim]) for k in keys})
        return cls(tuple(names), tuple(parts), tuple(written))

    def space(self) -> gymnasium.spaces.MultiDiscrete:
        return gymnasium.spaces.MultiDiscrete([len(n) for n in self.names])

    def command(self, action: jax.Array) -> Command:
        action = jnp.asarray(action, jnp.int32).reshape((len(self.names),))
        cmd = commands.noop()
        for i, (part, wrote) in enumerate(zip(self.parts, self.written, strict=True)):
            a = jnp.clip(action[i], 0, len(self.names[i]) - 1)
            for k in part:
                cmd[k] = jnp.where(wrote[k][a], part[k][a], cmd[k])
        return cmd


FIGHT_ACTIONS = DiscreteActions.of(
    [
        ("move forward", commands.move_forward()),
        ("move backward", commands.move_backward()),
        ("stop move", commands.make(forward=0)),  # strafe has its own stop (Malmö 'move 0')
        ("move left", commands.move_left()),
        ("move right", commands.move_right()),
        ("stop strafe", commands.stop_strafe()),
        ("target enemy", commands.target_enemy()),
        ("start attack", commands.start_attack()),
        ("stop attack", commands.stop_attack()),
    ]
)
"""Experiment 1's Discrete(9) action space (trees.md), in the thesis's order."""

# ----------------------------------------------------------------------------- observations
@dataclass(frozen=True)
class Feature:
    """One entry of a flat observation vector: `fn(obs) -> scalar`, bounded to [low, high]."""

    name: str
    fn: Callable[[Obs], jax.Array]
    low: float
    high: float


@dataclass(frozen=True)
class VectorObservation:
    """A flat float32 observation: the listed features in order, each clipped into its bounds."""

    features: tuple[Feature, ...]

    def __post_init__(self) -> None:
        if not self.features:
            raise ValueError("VectorObservation: needs at least one feature")
        for f in self.features:
            if not f.low <= f.high:
                raise ValueError(
                    f"VectorObservation: feature {f.name!r} has low {f.low} > high {f.high}"
                )

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.features)

    def space(self) -> gymnasium.spaces.Box:
        low = np.asarray([f.low for f in self.features], np.float32)
        high = np.asarray([f.high for f in self.features], np.float32)
        return gymnasium.spaces.Box(low, high, dtype=np.float32)

    def __call__(self, obs: Obs) -> jax.Array:
        values = [
            jnp.clip(jnp.asarray(f.fn(obs), jnp.float32), f.low, f.high) for f in self.features
        ]
        return jnp.stack(values)


def _f(key: str, scale: float = 1.0) -> Callable[[Obs], jax.Array]:
    return lambda obs: jnp.asarray(obs[key], jnp.float32) / scale


DISTANCE_SCALE = 10.0  # the thesis's starting distance: 1.0 in the scaled vector

_CONDITIONS = (
    Feature("enemy targeted?", _f("enemy_targeted"), 0.0, 1.0),
    Feature("enemy in range?", lambda o: o["enemy_distance"] < constants.REACH, 0.0, 1.0),
    Feature("safe distance?", lambda o: o["enemy_distance"] > constants.SAFE_DISTANCE, 0.0, 1.0),
)
_STATES = (
    Feature("forward state", _f("forward_state"), -1.0, 1.0),
    Feature("strafe state", _f("strafe_state"), -1.0, 1.0),
)
_DISTANCE = Feature("enemy distance / 10", _f("enemy_distance", DISTANCE_SCALE), 0.0, 10.0)

FIGHT_OBSERVATION = VectorObservation(
    (
        _DISTANCE,
        Feature("enemy yaw / 180", _f("enemy_yaw", 180.0), -1.0, 1.0),
        Feature("enemy pitch / 90", _f("enemy_pitch", 90.0), -1.0, 1.0),
        *_CONDITIONS,
        Feature("enemy close?", _f("enemy_close"), 0.0, 1.0),
        *_STATES,
        Feature("attack state", _f("attack_state"), 0.0, 1.0),
        Feature("health / 20", _f("health", constants.AGENT_MAX_HEALTH), 0.0, 1.0),
        Feature("enemy health / 20", _f("enemy_health", 20.0), 0.0, 5.0),
        Feature("enemy type", _f("enemy_type"), 0.0, float(constants.N_MOB_TYPES - 1)),
        Feature("on ground", _f("on_ground"), 0.0, 1.0),
    )
)
"""The default observation, 14 floats: enemy distance / 10 (clipped to [0, 10]; 100 blocks when
there is no enemy), enemy yaw / 180 and pitch / 90 (signed, relative to the agent's view), the
conditions `enemy targeted?`, `enemy in range?` (< 3.5), `safe distance?` (> 2.5), `enemy close?`
(0/1 each), forward and strafe settings (-1/0/1), attack setting (0/1), health / 20, enemy health
/ 20, enemy type (0 skeleton, 1 zombie, 2 creeper), on ground (0/1)."""

# ----------------------------------------------------------------------------- rewards
@dataclass(frozen=True)
class FightRewardWeights:
    """Table 2 (Experiment 1): `step` per step, `dealt` x damage dealt, `kill` on the enemy's
    death, `taken` x damage taken, `death` on the agent's death, all read from the observation
    after the step (`damage_dealt`, `enemy_killed`, `damage_taken`, `agent_died`)."""

    step: float = -0.1
    dealt: float = 10.0
    kill: float = 1000.0
    taken: float = -10.0
    death: float = -1000.0

    def of(self, obs: Obs) -> jax.Array:
        """The reward of one step, from the observation dict after it."""
        f32 = jnp.float32
        return (
            self.step
            + self.dealt * jnp.asarray(obs["damage_dealt"], f32)
            + self.kill * jnp.asarray(obs["enemy_killed"], f32)
            + self.taken * jnp.asarray(obs["damage_taken"], f32)
            + self.death * jnp.asarray(obs["agent_died"], f32)
        ).astype(f32)


FIGHT_REWARD = FightRewardWeights()
"""Table 2 with the thesis's numbers."""


def fight_reward(obs: Obs) -> jax.Array:
    """Table 2 (`FIGHT_REWARD`) of the observation dict after a step."""
    return FIGHT_REWARD.of(obs)


# ----------------------------------------------------------------------------- the env
def house_built(world: World, params: Params) -> jax.Array:
    """Whether a scenario with a blueprint has every blueprint block in place."""
    return jnp.any(params.blueprint_cells >= 0) & jnp.all(world.blueprint_done)


def end_flags(world: World, params: Params) -> tuple[jax.Array, jax.Array]:
    """(terminated, truncated) of a world after a step: over by an event, or by the time limit."""
    ev = world.events
    event = ev.enemy_killed | ev.agent_died | (world.agent.health <= 0) | house_built(world, params)
    event = event | (params.ends_on_enemy_death & ~world.mobs.alive[0])
    terminated = world.mission_over & (event | (world.tick < params.time_limit))
    return terminated, world.mission_over & ~terminated


@dataclass(frozen=True, eq=False)
class SimEnv:
    """One scenario as a functional RL environment (see the module docstring for the protocol).

    `scenario` is a scenario name (`sims.SCENARIOS`) or a `(params, static)` pair from
    `sims.make_scenario`.
    """

    scenario: str | tuple[Params, StaticParams] = "skeleton_arena"
    action_set: DiscreteActions | MultiDiscreteActions = FIGHT_ACTIONS
    observation: VectorObservation = FIGHT_OBSERVATION
    reward_fn: Callable[[Obs], jax.Array] = fight_reward
    _resolved: tuple[Params, StaticParams] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if isinstance(self.scenario, str):
            resolved = sims.make_scenario(self.scenario)
        elif isinstance(self.scenario, tuple) and len(self.scenario) == 2:
            resolved = self.scenario
        else:
            raise TypeError(
                f"SimEnv: scenario must be a name or a (params, static) pair, "
                f"got {type(self.scenario).__name__}"
            )
        if not isinstance(resolved[1], StaticParams):
            raise TypeError(
                f"SimEnv: scenario static part must be StaticParams, "
                f"got {type(resolved[1]).__name__}"
            )
        if not isinstance(self.action_set, (DiscreteActions, MultiDiscreteActions)):
            raise TypeError(
                f"SimEnv: action_set must be DiscreteActions or MultiDiscreteActions, "
                f"got {type(self.action_set).__name__}"
            )
        if not isinstance(self.observation, VectorObservation):
            raise TypeError(
                f"SimEnv: observation must be a VectorObservation, "
                f"got {type(self.observation).__name__}"
            )
        object.__setattr__(self, "_resolved", resolved)

    @property
    def static(self) -> StaticParams:
        return self._resolved[1]

    @property
    def default_params(self) -> Params:
        return self._resolved[0]

    @property
    def name(self) -> str:
        return self.static.scenario

    def reset(self, key: jax.Array, params: Params) -> tuple[jax.Array, World]:
        """A new world; in a mob rotation the enemy type is drawn from the key."""
        k_mission, k_world = jax.random.split(key)
        mission = jax.random.randint(k_mission, (), 0, self.static.n_mob_types)
        world = sims.reset(k_world, params, self.static, mission)
        return self.observe(world, params), world

    def observe(self, world: World, params: Params) -> jax.Array:
        """The observation vector of a world."""
        return self.observation(sims.observe(world, params))

    def step(
        self, key: jax.Array, state: World, action: jax.Array, params: Params
    ) -> tuple[jax.Array, World, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
        del key  # the world carries its own key; the protocol's key is for stochastic envs
        world = sims.step(state, self.action_set.command(action), params, checked=True)
        obs = sims.observe(world, params)
        terminated, truncated = end_flags(world, params)
        info = {
            "enemy_killed": obs["enemy_killed"],
            "agent_died": obs["agent_died"],
            "damage_dealt": obs["damage_dealt"],
            "damage_taken": obs["damage_taken"],
        }
        return self.observation(obs), world, self.reward_fn(obs), terminated, truncated, info

    def observation_space(self, params: Params | None = None) -> gymnasium.spaces.Box:
        return self.observation.space()

    def action_space(self, params: Params | None = None) -> gymnasium.spaces.Space:
        return self.action_set.space()


@partial(jax.jit, static_argnums=0)
def jit_reset(env: SimEnv, key: jax.Array, params: Params) -> tuple[jax.Array, World]:
    """`env.reset` jitted, one compilation per env object (shared by every caller)."""
    return env.reset(key, params)


@partial(jax.jit, static_argnums=0)
def jit_step(env: SimEnv, key: jax.Array, state: World, action: jax.Array, params: Params):
    """`env.step` jitted, one compilation per env object (shared by every caller)."""
    return env.step(key, state, action, params)

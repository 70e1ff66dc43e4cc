"""The learning nodes' observation and action sets (Tables 1 and 3; trees.md, Section 4).

- `observation(name)` for `OBSERVATION_NAMES`: conditions and features of the observation dict;
- `actions(name)` for `ACTION_SET_NAMES`: the node's actions (action groups for "multi");
- `distance_feature()`, `enemy_type_feature()`: the continuous distance and the enemy type.
"""

from __future__ import annotations

from typing import Any

import gymnasium.spaces as spaces
import jax.numpy as jnp

from jaxbt import RUNNING, Action, Condition, Feature, act
from sims import commands
from sims.grid import is_solid
from sims.house import towards
from train.thesis.house_leaves import GOAL, goal_distance
from train.thesis.leaves import (
    ENEMY_TYPES,
    ThesisTreeError,
    compass_actions,
    fight_actions,
    fight_conditions,
    multi_actions,
)

MAX_DISTANCE = 20.0
"""Continuous distance features are clipped to [0, MAX_DISTANCE] blocks, then scaled to [-1, 1]:
farther than the fight goes, so the clip bounds only far-off enemies and the no-enemy value."""

OBSERVATION_NAMES = ("3 obs", "5 obs", "continuous", "4 obs continuous")
"""Table 3's observation sets: the 3 conditions; plus own forward and strafe settings; the
continuous distance; distance, targeted and the two settings."""

ACTION_SET_NAMES = ("9 actions", "8 move", "8 move stop", "multi")
"""Table 3's action sets: Discrete(9), Discrete(12), Discrete(12) one-tick moves, MultiDiscrete."""


def _state_feature(name: str, key: str) -> Feature:
    """A persisting motion setting (-1, 0, 1) as a Discrete(3) feature (one-hot for the net)."""
    return Feature(name, lambda obs, bb: jnp.asarray(obs[key], jnp.int32),
                   spaces.Discrete(3, start=-1))


def distance_feature(max_distance: float = MAX_DISTANCE) -> Feature:
    """The eye-to-enemy distance in blocks, clipped to [0, max_distance]."""
    return Feature(
        "enemy distance",
        lambda obs, bb: jnp.clip(jnp.asarray(obs["enemy_distance"], jnp.float32), 0.0,
                                 max_distance).reshape((1,)),
        spaces.Box(0.0, max_distance, shape=(1,)),
    )


def enemy_type_feature() -> Feature:
    """`obs["enemy_type"]` as Discrete(3) (`leaves.ENEMY_TYPES`)."""
    return Feature("enemy type", lambda obs, bb: jnp.asarray(obs["enemy_type"], jnp.int32),
                   spaces.Discrete(len(ENEMY_TYPES)))


def _observations() -> dict[str, tuple[Condition | Feature, ...]]:
    c = fight_conditions()
    conditions = (c["enemy in range?"], c["safe distance?"], c["enemy targeted?"])
    states = (_state_feature("forward state", "forward_state"),
              _state_feature("strafe state", "strafe_state"))
    return {
        "3 obs": conditions,
        "5 obs": conditions + states,
        "continuous": (distance_feature(),),
        "4 obs continuous": (distance_feature(), c["enemy targeted?"]) + states,
    }


def observation(name: str) -> tuple[Condition | Feature, ...]:
    """The observation features of one of `OBSERVATION_NAMES`."""
    table = _observations()
    if name not in table:
        raise ThesisTreeError(f"unknown observation set {name!r}; known: {list(table)}")
    return table[name]


def actions(name: str) -> tuple[Any, ...]:
    """The actions (or action groups, for 'multi') of one of `ACTION_SET_NAMES`."""
    if name == "9 actions":
        return tuple(fight_actions().values())
    if name == "8 move":
        return tuple(compass_actions(stop_after=False))
    if name == "8 move stop":
        return tuple(compass_actions(stop_after=True))
    if name == "multi":
        return multi_actions()
    raise ThesisTreeError(f"unknown action set {name!r}; known: {list(ACTION_SET_NAMES)}")


# ---------------------------------------------------------------- Experiment 4 (house)

MOVEMENT_RANGE = 50.0
"""Movement's distance to its goal is clipped to [0, MOVEMENT_RANGE] (Section 7.2)."""

TARGETING_DISTANCE = 5.0
"""Targeting's distance to the face is clipped to [0, TARGETING_DISTANCE] (Section 7.2)."""

MOVEMENT_TURN = 15.0
"""Degrees Movement's turn left/right turns in one tick."""

TARGETING_TURN = 5.0
"""Degrees Targeting's turns and pitches change the view in one tick (finer than Movement's)."""


def _box(name: str, fn, lo: float, hi: float) -> Feature:
    return Feature(name, lambda obs, bb: jnp.clip(jnp.asarray(fn(obs, bb), jnp.float32), lo,
                                                  hi).reshape((1,)),
                   spaces.Box(lo, hi, shape=(1,)))


def surroundings_feature() -> Feature:
    """The 3x4x3 blocks around the agent (`obs["surroundings"]`) as 36 solid (1) / free (0)."""
    def fn(obs, bb):
        s = obs["surroundings"].reshape(-1)
        return is_solid(s).astype(jnp.float32)
    return Feature("surroundings", fn, spaces.Box(0.0, 1.0, shape=(36,)))


def movement_observation() -> tuple[Feature, ...]:
    """*Movement: distance [0, 50] and yaw [-180, 180] to the `goal` entry, the surroundings."""
    def towards_goal(obs, bb):
        return towards(obs, bb[GOAL][:3])

    return (_box("goal distance", lambda o, b: goal_distance(o, b[GOAL]), 0.0, MOVEMENT_RANGE),
            _box("goal yaw", lambda o, b: towards_goal(o, b)[1], -180.0, 180.0),
            surroundings_feature())


def targeting_observation() -> tuple[Feature, ...]:
    """*Targeting: distance [0, 5], yaw and pitch [-180, 180] to the face to place against,
    the surroundings."""
    return (_box("face distance", lambda o, b: o["face_distance"], 0.0, TARGETING_DISTANCE),
            _box("face yaw", lambda o, b: o["face_yaw"], -180.0, 180.0),
            _box("face pitch", lambda o, b: o["face_pitch"], -180.0, 180.0),
            surroundings_feature())


def _motion(name: str, slow: bool, **fields: Any) -> Action:
    return Action(name, lambda obs, bb: act(RUNNING, slow=slow, **fields))


def house_actions(targeting: bool) -> tuple[Action, ...]:
    """Section 7.2's action space: 8 moves, turn left/right, pitch up/down (Targeting only),
    jump, no-op; Targeting's moves are slow (`slow`) and its turns finer. Every action sets the
    walk: a move walks its way, the others stand still, so no choice carries on a walk that a
    node (or the other node, before it took over) chose earlier and its observation lacks."""
    turn = TARGETING_TURN if targeting else MOVEMENT_TURN
    moves = [commands.move(d) for d in commands.COMPASS]
    out = [_motion(f"move {d}", targeting, forward=int(m["forward"]), strafe=int(m["strafe"]),
                   attack=0) for d, m in zip(commands.COMPASS, moves, strict=True)]
    still = {"forward": 0, "strafe": 0, "attack": 0}  # the agent's walk persists otherwise
    out += [_motion("turn left", targeting, turn=-turn, **still),
            _motion("turn right", targeting, turn=turn, **still)]
    if targeting:
        out += [_motion("pitch up", True, pitch=-turn, **still),
                _motion("pitch down", True, pitch=turn, **still)]
    out += [_motion("jump", targeting, jump=True, **still), _motion("no-op", targeting, **still)]
    return tuple(out)


__all__ = [
    "MOVEMENT_RANGE", "MOVEMENT_TURN", "TARGETING_DISTANCE", "TARGETING_TURN",
    "house_actions", "movement_observation", "surroundings_feature", "targeting_observation",
    "ACTION_SET_NAMES", "MAX_DISTANCE", "OBSERVATION_NAMES", "actions", "distance_feature",
    "enemy_type_feature", "observation",
]

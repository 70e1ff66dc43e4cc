"""The learning nodes' observation and action sets (Tables 1 and 3; trees.md, Section 4).

- `observation(name)` for `OBSERVATION_NAMES`: conditions and features of the observation dict;
- `actions(name)` for `ACTION_SET_NAMES`: the node's actions (action groups for "multi");
- `distance_feature()`, `enemy_type_feature()`: the continuous distance and the enemy type.
"""

from __future__ import annotations

from typing import Any

import gymnasium.spaces as spaces
import jax.numpy as jnp

from jaxbt import Condition, Feature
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


__all__ = [
    "ACTION_SET_NAMES", "MAX_DISTANCE", "OBSERVATION_NAMES", "actions", "distance_feature",
    "enemy_type_feature", "observation",
]

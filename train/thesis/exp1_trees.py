"""Experiment 1's trees over the simulator's observation and command dicts (trees.md, Section 4).

- `manual_tree()`: Figure 13, the hand-designed fighting tree.
- `learning_tree(observation, actions)`: Figure 15, `->[ (enemy close?), *Fight ]`, with one of the
  observation sets of `OBSERVATIONS` and one of the action sets of `ACTION_SETS` (Table 3's rows).
- `compile_fight_tree(tree, params, static, policies)`: compile against the real simulator's
  observation and command dicts.

Conditions and actions are jaxbt's Experiment 1 leaves (`jaxbt.examples`): the actions write the
command fields of docs/interfaces.md, so `stop move` stops the forward/backward setting only (the
thesis keeps `stop strafe` as its own action).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium.spaces as spaces
import jax
import jax.numpy as jnp

import sims
from jaxbt import (
    RUNNING,
    SUCCESS,
    Action,
    CompiledTree,
    Condition,
    Fallback,
    Feature,
    LearningAction,
    Node,
    Sequence,
    act,
    compile,
)
from jaxbt.examples import IN_RANGE, SAFE_DISTANCE, fight_actions, fight_conditions, figure13
from sims.state import Params, StaticParams

FIGHT_NODE = "Fight"
"""The name of Figure 15's learning node (its key in policies and parameters)."""

MAX_DISTANCE = 20.0
"""Continuous distance features are clipped to [0, MAX_DISTANCE] blocks, then scaled to [-1, 1]
(the arena's diagonal is about 34 blocks; the fight happens within 12)."""


class ThesisTreeError(ValueError):
    """An unknown observation or action set name."""


# ---------------------------------------------------------------- observation features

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


def _observations() -> dict[str, tuple[Condition | Feature, ...]]:
    c = fight_conditions(IN_RANGE, SAFE_DISTANCE)
    conditions = (c["enemy in range?"], c["safe distance?"], c["enemy targeted?"])
    states = (_state_feature("forward state", "forward_state"),
              _state_feature("strafe state", "strafe_state"))
    return {
        "3 obs": conditions,
        "5 obs": conditions + states,
        "continuous": (distance_feature(),),
        "4 obs continuous": (distance_feature(), c["enemy targeted?"]) + states,
    }


OBSERVATION_NAMES = ("3 obs", "5 obs", "continuous", "4 obs continuous")
"""Table 3's observation sets: the 3 conditions; plus own forward and strafe settings; the
continuous distance; distance, targeted and the two settings."""


def observation(name: str) -> tuple[Condition | Feature, ...]:
    """The observation features of one of `OBSERVATION_NAMES`."""
    table = _observations()
    if name not in table:
        raise ThesisTreeError(f"unknown observation set {name!r}; known: {list(table)}")
    return table[name]


# ---------------------------------------------------------------- action sets

COMPASS = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")
_COMPASS_SETTINGS = {"N": (1, 0), "NE": (1, 1), "E": (0, 1), "SE": (-1, 1),
                     "S": (-1, 0), "SW": (-1, -1), "W": (0, -1), "NW": (1, -1)}


def _action(name: str, status: int, **fields: Any) -> Action:
    return Action(name, lambda obs, bb: act(status, **fields))


def compass_actions(stop_after: bool) -> list[Action]:
    """8 compass moves relative to the heading (N forward, E right), then stop, target, start and
    stop attack. With `stop_after`, every action leaves both motion settings at 0 unless it is a
    move, so each move lasts exactly the tick it was chosen in ("8 move stop")."""
    suffix = " (1 tick)" if stop_after else ""
    still = {"forward": 0, "strafe": 0} if stop_after else {}
    moves = [_action(f"move {d}{suffix}", RUNNING, forward=f, strafe=s)
             for d, (f, s) in _COMPASS_SETTINGS.items()]
    return moves + [
        _action("stop move", SUCCESS, forward=0, strafe=0),
        _action(f"target enemy{suffix}", SUCCESS, look_at_enemy=True, **still),
        _action(f"start attack{suffix}", SUCCESS, attack=1, **still),
        _action(f"stop attack{suffix}", SUCCESS, attack=0, **still),
    ]


def multi_actions() -> tuple[tuple[Action, ...], ...]:
    """The 'multi' MultiDiscrete([3, 3, 4]) groups: {forward, stop, backward} x {left, stop,
    right} x {start attack, no-op, stop attack, target enemy}."""
    a = fight_actions()
    return (
        (a["move forward"], a["stop move"], a["move backward"]),
        (a["move left"], a["stop strafe"], a["move right"]),
        (a["start attack"], _action("no-op", SUCCESS), a["stop attack"], a["target enemy"]),
    )


ACTION_SET_NAMES = ("9 actions", "8 move", "8 move stop", "multi")
"""Table 3's action sets: Discrete(9), Discrete(12), Discrete(12) one-tick moves, MultiDiscrete."""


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


# ---------------------------------------------------------------- trees


def manual_tree(aim_first: bool = True) -> Node:
    """Figure 13: aim, approach into range, back off when too close, stop, strafe left, attack.

    trees.md puts `?[ (enemy targeted?), target enemy ]` after the moves (`aim_first=False`,
    `jaxbt.examples.figure13`). In the simulator that order never aims while approaching,
    because `move forward` returns RUNNING and the reactive Sequence stops there: the agent
    walks off along its first heading while the skeleton side-steps, and loses every mission.
    Aiming first is the order that fights as the thesis describes.
    """
    if not aim_first:
        return figure13(IN_RANGE, SAFE_DISTANCE)
    c, a = fight_conditions(IN_RANGE, SAFE_DISTANCE), fight_actions()
    return Sequence([
        c["enemy close?"],
        Fallback([c["enemy targeted?"], a["target enemy"]]),
        Fallback([c["enemy in range?"], a["move forward"]]),
        Fallback([c["safe distance?"], a["move backward"]]),
        a["stop move"],
        a["move left"],
        a["start attack"],
    ], name="fight")


def learning_tree(observation_set: str = "5 obs", action_set: str = "9 actions") -> Node:
    """Figure 15: `->[ (enemy close?), *Fight ]` with the named observation and action sets."""
    node = LearningAction(FIGHT_NODE, actions(action_set), observation(observation_set))
    return Sequence([fight_conditions()["enemy close?"], node], name="learning fight")


def example_observation(params: Params, static: StaticParams) -> dict[str, jax.Array]:
    """Zeros shaped like `sims.observe` of one world of the scenario (what `compile` checks
    leaves against); no world is generated."""
    key = jax.eval_shape(jax.random.key, 0)
    shapes = jax.eval_shape(lambda k: sims.observe(sims.reset(k, params, static), params), key)
    return {k: jnp.zeros(s.shape, s.dtype) for k, s in shapes.items()}


def compile_fight_tree(tree: Node, params: Params, static: StaticParams,
                       policies: Mapping[str, Callable[..., Any]] | None = None,
                       name: str = "fight") -> CompiledTree:
    """Compile an Experiment 1 tree against the simulator's observation and command dicts."""
    return compile(tree, obs=example_observation(params, static), command=sims.commands.noop(),
                   policies=policies, name=name)


__all__ = [
    "ACTION_SET_NAMES", "COMPASS", "FIGHT_NODE", "MAX_DISTANCE", "OBSERVATION_NAMES",
    "ThesisTreeError", "actions", "compass_actions", "compile_fight_tree", "distance_feature",
    "example_observation", "learning_tree", "manual_tree", "multi_actions", "observation",
]

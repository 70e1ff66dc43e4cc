"""The conditions and actions of Experiments 1-3 over the simulator's dicts (trees.md, Sections
4-6): conditions read `sims.observe`'s observation dict, actions write `sims.commands`' command
fields, and `compile_fight_tree` compiles a tree of them against both.

- Experiment 1: `fight_conditions()` (enemy close / in range / safe distance / targeted),
  `fight_actions()` (the 9 actions), `compass_actions(stop_after)` (the 8 compass moves and
  friends), `multi_actions()` (the MultiDiscrete groups).
- Experiments 2 and 3: `blocked(d)`, `jump_action()`, `enemy_is(kind)`,
  `turn_towards_enemy(stop_motion)`, `move_with_jump(d)` (Figure 23).

The reach and safe distance are the simulator's (`sims.constants.REACH`, `SAFE_DISTANCE`), the
compass its command order (`sims.commands.COMPASS`). Actions write the command fields of
docs/interfaces.md, so `stop move` stops the forward/backward setting only (the thesis keeps
`stop strafe` as its own action).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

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
    Inverter,
    Node,
    Sequence,
    SubTree,
    act,
    compile,
)
from sims import commands, constants
from sims.state import Params, StaticParams

IN_RANGE = constants.REACH
"""`enemy in range?`: the enemy is nearer than this many blocks (the thesis's reach)."""

SAFE_DISTANCE = constants.SAFE_DISTANCE
"""`safe distance?`: the enemy is farther than this many blocks."""

ENEMY_TYPES = tuple(t.name.lower() for t in constants.MobType)
"""`obs["enemy_type"]` values 0, 1, 2: skeleton, zombie, creeper."""


class ThesisTreeError(ValueError):
    """An unknown observation set, action set, direction or enemy type."""


# ---------------------------------------------------------------- Experiment 1


def _action(name: str, status: int, **fields: Any) -> Action:
    return Action(name, lambda obs, bb: act(status, **fields))


def fight_conditions(reach: float = IN_RANGE, safe: float = SAFE_DISTANCE
                     ) -> dict[str, Condition]:
    """The conditions of Experiment 1 by name: enemy close/in range/safe distance/targeted."""
    return {
        "enemy close?": Condition("enemy close?", lambda obs, bb: obs["enemy_close"]),
        "enemy in range?": Condition("enemy in range?",
                                     lambda obs, bb: obs["enemy_distance"] < reach),
        "safe distance?": Condition("safe distance?",
                                    lambda obs, bb: obs["enemy_distance"] > safe),
        "enemy targeted?": Condition("enemy targeted?", lambda obs, bb: obs["enemy_targeted"]),
    }


def fight_actions() -> dict[str, Action]:
    """The 9 actions of Experiment 1 by name (trees.md: motions RUNNING, settings SUCCESS)."""
    return {
        "move forward": _action("move forward", RUNNING, forward=1),
        "move backward": _action("move backward", RUNNING, forward=-1),
        "stop move": _action("stop move", SUCCESS, forward=0),
        "move left": _action("move left", SUCCESS, strafe=-1),
        "move right": _action("move right", SUCCESS, strafe=1),
        "stop strafe": _action("stop strafe", SUCCESS, strafe=0),
        "target enemy": _action("target enemy", SUCCESS, look_at_enemy=True),
        "start attack": _action("start attack", SUCCESS, attack=1),
        "stop attack": _action("stop attack", SUCCESS, attack=0),
    }


def compass_actions(stop_after: bool) -> list[Action]:
    """8 compass moves relative to the heading (N forward, E right; `sims.commands.COMPASS`
    order), then stop, target, start and stop attack. With `stop_after`, every action leaves
    both motion settings at 0 unless it is a move, so each move lasts exactly the tick it was
    chosen in ("8 move stop")."""
    suffix = " (1 tick)" if stop_after else ""
    still = {"forward": 0, "strafe": 0} if stop_after else {}
    moves = []
    for d in commands.COMPASS:
        cmd = commands.move(d)
        moves.append(_action(f"move {d}{suffix}", RUNNING, forward=int(cmd["forward"]),
                             strafe=int(cmd["strafe"])))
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


def figure13_obs() -> dict[str, jax.Array]:
    """An example (unbatched) observation with the keys Experiment 1's conditions read."""
    return {"enemy_close": jnp.asarray(True), "enemy_distance": jnp.asarray(10.0, jnp.float32),
            "enemy_targeted": jnp.asarray(False)}


def random_figure13_obs(key: jax.Array, batch: int, max_distance: float = 6.0,
                        p_close: float = 0.8, p_targeted: float = 0.5) -> dict[str, jax.Array]:
    """A batch of random observations that takes every branch of Figure 13 often."""
    k_close, k_dist, k_targ = jax.random.split(key, 3)
    return {
        "enemy_close": jax.random.bernoulli(k_close, p_close, (batch,)),
        "enemy_distance": jax.random.uniform(k_dist, (batch,), jnp.float32, 0.0, max_distance),
        "enemy_targeted": jax.random.bernoulli(k_targ, p_targeted, (batch,)),
    }


# ---------------------------------------------------------------- Experiments 2 and 3


def _compass_index(direction: str) -> int:
    if direction not in commands.COMPASS:
        raise ThesisTreeError(f"unknown direction {direction!r}; known: {commands.COMPASS}")
    return commands.COMPASS.index(direction)


def blocked(direction: str) -> Condition:
    """(blocked toward d?): a solid block at foot height toward compass direction d."""
    i = _compass_index(direction)
    return Condition(f"blocked {direction}?", lambda obs, bb: obs["blocked"][i])


def jump_action() -> Action:
    return Action("jump", lambda obs, bb: act(SUCCESS, jump=True))


def enemy_is(kind: str) -> Condition:
    """(enemy is <kind>?) from `obs["enemy_type"]`."""
    if kind not in ENEMY_TYPES:
        raise ThesisTreeError(f"unknown enemy type {kind!r}; known: {ENEMY_TYPES}")
    t = ENEMY_TYPES.index(kind)
    return Condition(f"enemy is {kind}?", lambda obs, bb: obs["enemy_type"] == t)


def turn_towards_enemy(stop_motion: bool) -> Node:
    """`?[ (enemy targeted?), turn towards enemy ]`: RUNNING while turning (Section 5.1)."""
    still = {"forward": 0, "strafe": 0} if stop_motion else {}
    turn = Action("turn towards enemy",
                  lambda obs, bb: act(RUNNING, turn_to_enemy=True, **still))
    return Fallback([fight_conditions()["enemy targeted?"], turn], name="turn branch")


def move_with_jump(direction: str, move: Action | None = None) -> Node:
    """Figure 23, `->[ ?[ !(blocked toward d?), jump ], move d ]`: jump first where the way
    toward `direction` is blocked, then move. `move` defaults to the one-tick compass move of
    "8 move stop"."""
    if move is None:
        move = compass_actions(stop_after=True)[_compass_index(direction)]
    body = Sequence([Fallback([Inverter(blocked(direction)), jump_action()]), move])
    return SubTree(f"Move with jump: {direction}", body)


# ---------------------------------------------------------------- compiling


def example_observation(params: Params, static: StaticParams) -> dict[str, jax.Array]:
    """Zeros shaped like `sims.observe` of one world of the scenario (what `compile` checks
    leaves against); no world is generated."""
    key = jax.eval_shape(jax.random.key, 0)
    shapes = jax.eval_shape(lambda k: sims.observe(sims.reset(k, params, static), params), key)
    return {k: jnp.zeros(s.shape, s.dtype) for k, s in shapes.items()}


def compile_fight_tree(tree: Node, params: Params, static: StaticParams,
                       policies: Mapping[str, Callable[..., Any]] | None = None,
                       name: str = "fight") -> CompiledTree:
    """Compile a tree of these leaves against the simulator's observation and command dicts
    (`sims.commands.noop()` is the command template)."""
    return compile(tree, obs=example_observation(params, static), command=commands.noop(),
                   policies=policies, name=name)


__all__ = [
    "ENEMY_TYPES", "IN_RANGE", "SAFE_DISTANCE", "ThesisTreeError", "blocked", "compass_actions",
    "compile_fight_tree", "enemy_is", "example_observation", "fight_actions", "fight_conditions",
    "figure13_obs", "jump_action", "move_with_jump", "multi_actions", "random_figure13_obs",
    "turn_towards_enemy",
]

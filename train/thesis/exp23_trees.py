"""Experiments 2 and 3's trees over the simulator's observation and command dicts (trees.md,
Sections 5 and 6).

- `move_with_jump(d)`: Figure 23, `->[ ?[ !(blocked toward d?), jump ], move d ]`.
- `manual_tree2()`: Figure 21, Experiment 1's manual tree (aiming first) with every move a
  `{Move with jump: d}` and `target enemy` replaced by `?[ (enemy targeted?), turn towards enemy ]`.
- `control_node(turn)`, `control_tree(turn)`: Figure 22 (`turn=False`) and Figure 24
  (`turn=True`): `->[ (enemy close?), *Control[ {Move with jump: d} x 8, stop move, target,
  start attack, stop attack ] ]`, the children in the order of Experiment 1's "8 move stop"
  actions, and the same "5 obs" observation, so that policy fits this node unchanged.
- `type_tree(n_types, observe_type)`: Figures 30 and 31, one copy of Figure 24's `*Control` per
  enemy type (`train.policies.copy_subtree`), chosen by `(enemy is creeper?)` /
  `(enemy is zombie?)`; the nodes of the types in `observe_type` also observe the enemy type.
- `control_tree(turn=True, observe_type=True)`: Observation's tree, Figure 24 whose node also
  observes the enemy type (Discrete(3)).

Motions follow "8 move stop": every child that is not a move sets both motion settings to 0,
so a move lasts the ticks it is chosen in. `(enemy targeted?)` succeeding in the turning branch
writes no command (as in Figure 24: the branch is a condition then), so a motion may carry on.
"""

from __future__ import annotations

import gymnasium.spaces as spaces
import jax.numpy as jnp

from jaxbt import (
    RUNNING,
    SUCCESS,
    Action,
    Condition,
    Fallback,
    Feature,
    Inverter,
    LearningControl,
    Node,
    Sequence,
    SubTree,
    act,
)
from jaxbt.examples import IN_RANGE, SAFE_DISTANCE, fight_actions, fight_conditions
from train.nodes.policies import copy_subtree
from train.thesis import exp1_trees as tt

CONTROL_NODE = "Control"
"""The name of Figure 22/24's learning control-flow node."""

ENEMY_TYPES = ("skeleton", "zombie", "creeper")
"""`obs["enemy_type"]` values 0, 1, 2."""

TYPE_GROUPS: dict[int, tuple[tuple[str, ...], ...]] = {
    2: (("creeper",), ("skeleton", "zombie")),
    3: (("creeper",), ("zombie",), ("skeleton",)),
}
"""The branches of Figures 30 (2 types) and 31 (3 types), first match first; the last branch
has no condition (it takes every other type)."""


def type_node_name(group: tuple[str, ...]) -> str:
    """The learning node of one branch: ('skeleton', 'zombie') -> 'Control skeleton zombie'."""
    return " ".join((CONTROL_NODE, *group))


# ---------------------------------------------------------------- leaves


def blocked(direction: str) -> Condition:
    """(blocked toward d?): a solid block at foot height toward compass direction d."""
    i = tt.COMPASS.index(direction)
    return Condition(f"blocked {direction}?", lambda obs, bb: obs["blocked"][i])


def jump_action() -> Action:
    return Action("jump", lambda obs, bb: act(SUCCESS, jump=True))


def enemy_is(kind: str) -> Condition:
    """(enemy is <kind>?) from `obs["enemy_type"]`."""
    t = ENEMY_TYPES.index(kind)
    return Condition(f"enemy is {kind}?", lambda obs, bb: obs["enemy_type"] == t)


def turn_towards_enemy(stop_motion: bool) -> Node:
    """`?[ (enemy targeted?), turn towards enemy ]`: RUNNING while turning (Section 5.1)."""
    still = {"forward": 0, "strafe": 0} if stop_motion else {}
    turn = Action("turn towards enemy",
                  lambda obs, bb: act(RUNNING, turn_to_enemy=True, **still))
    return Fallback([fight_conditions()["enemy targeted?"], turn], name="turn branch")


def move_with_jump(direction: str, move: Action | None = None) -> Node:
    """Figure 23: jump first where the way toward `direction` is blocked, then move. `move`
    defaults to the one-tick compass move of "8 move stop"."""
    if move is None:
        move = tt.compass_actions(stop_after=True)[tt.COMPASS.index(direction)]
    body = Sequence([Fallback([Inverter(blocked(direction)), jump_action()]), move])
    return SubTree(f"Move with jump: {direction}", body)


# ---------------------------------------------------------------- Experiment 2


def manual_tree2() -> Node:
    """Figure 21: aim by turning, approach into range, back off, stop, strafe left, attack; each
    move jumps where blocked (motions as in Experiment 1's manual tree)."""
    c = fight_conditions(IN_RANGE, SAFE_DISTANCE)
    a = fight_actions()
    return Sequence([
        c["enemy close?"],
        turn_towards_enemy(stop_motion=False),
        Fallback([c["enemy in range?"], move_with_jump("N", a["move forward"])]),
        Fallback([c["safe distance?"], move_with_jump("S", a["move backward"])]),
        a["stop move"],
        move_with_jump("W", a["move left"]),
        a["start attack"],
    ], name="manual jump fight")


def control_children(turn: bool) -> list[Node]:
    """The 12 children of `*Control`, in "8 move stop" order."""
    rest = tt.compass_actions(stop_after=True)[8:]
    if turn:
        rest[1] = turn_towards_enemy(stop_motion=True)
    return [move_with_jump(d) for d in tt.COMPASS] + rest


def control_node(turn: bool = False, name: str = CONTROL_NODE,
                 observe_type: bool = False) -> LearningControl:
    """Figure 22's (or with `turn` Figure 24's) learning control-flow node, observing "5 obs"
    (plus the enemy type as Discrete(3) with `observe_type`)."""
    observation = tt.observation("5 obs")
    if observe_type:
        observation = observation + (enemy_type_feature(),)
    return LearningControl(name, control_children(turn), observation)


def enemy_type_feature() -> Feature:
    return Feature("enemy type", lambda obs, bb: jnp.asarray(obs["enemy_type"], jnp.int32),
                   spaces.Discrete(len(ENEMY_TYPES)))


def control_tree(turn: bool = False, observe_type: bool = False) -> Node:
    """Figure 22 / Figure 24: `->[ (enemy close?), *Control[...] ]`."""
    return Sequence([fight_conditions()["enemy close?"],
                     control_node(turn, observe_type=observe_type)], name="control fight")


# ---------------------------------------------------------------- Experiment 3


def type_tree(n_types: int, observe_type: frozenset[str] | set[str] = frozenset()) -> Node:
    """Figure 30 (`n_types=2`) or 31 (3): a copy of Figure 24's `*Control` per branch of
    `TYPE_GROUPS[n_types]`, each its own learning node named by `type_node_name`. A branch
    whose group has an enemy in `observe_type` also observes the enemy type (as Observation's
    `control_tree`), so that node takes the Observation policy unchanged."""
    if n_types not in TYPE_GROUPS:
        raise tt.ThesisTreeError(f"n_types must be one of {sorted(TYPE_GROUPS)}, got {n_types}")
    unknown = sorted(set(observe_type) - set(ENEMY_TYPES))
    if unknown:
        raise tt.ThesisTreeError(f"type_tree: observe_type names unknown enemy types {unknown}; "
                                 f"known: {ENEMY_TYPES}")
    groups = TYPE_GROUPS[n_types]
    branches: list[Node] = []
    for i, group in enumerate(groups):
        template = control_node(turn=True, observe_type=bool(set(group) & set(observe_type)))
        node = copy_subtree(template, {CONTROL_NODE: type_node_name(group)})
        if i == len(groups) - 1:
            branches.append(node)
        else:
            test = enemy_is(group[0])
            branches.append(Sequence([test, node], name=f"{'/'.join(group)} branch"))
    return Sequence([fight_conditions()["enemy close?"],
                     Fallback(branches, name="type switch")], name=f"{n_types} types fight")


def type_node_names(n_types: int) -> tuple[str, ...]:
    return tuple(type_node_name(g) for g in TYPE_GROUPS[n_types])


def node_for_type(n_types: int, enemy: str) -> str:
    """Which learning node of `type_tree(n_types)` fights `enemy`."""
    for group in TYPE_GROUPS[n_types]:
        if enemy in group:
            return type_node_name(group)
    raise tt.ThesisTreeError(f"unknown enemy type {enemy!r}; known: {ENEMY_TYPES}")


__all__ = [
    "CONTROL_NODE", "ENEMY_TYPES", "TYPE_GROUPS", "blocked", "control_children", "control_node",
    "control_tree", "enemy_is", "enemy_type_feature", "jump_action", "manual_tree2",
    "move_with_jump", "node_for_type", "turn_towards_enemy", "type_node_name", "type_node_names",
    "type_tree",
]

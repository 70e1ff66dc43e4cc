"""The thesis's example trees over plain obs/command dicts (as reconstructed in trees.md).

The bottle example (Figures 1, 7, 8, 9) runs in a symbolic world of boolean facts: an action,
ticked while its preconditions hold, makes its postconditions true by the next tick. Figure 13
is the manual fighting tree of Experiment 1 over the observation and command fields of
docs/interfaces.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from collections.abc import Sequence as SequenceT
from typing import Any

import jax
import jax.numpy as jnp

from jaxbt.nodes import Action, Condition, Fallback, Node, Sequence, act
from jaxbt.patterns import ActionTemplate, back_chain, explicit_success, implicit_sequence
from jaxbt.status import RUNNING, SUCCESS

# ---------------------------------------------------------------- symbolic worlds


def fact(name: str) -> Condition:
    """A condition that reads the boolean fact `name` from the observation: '(bottle filled?)'
    for the fact 'bottle_filled'."""
    return Condition(name.replace("_", " ") + "?", lambda obs, bb: obs[name])


def symbolic_action(command: str, postconditions: SequenceT[str]) -> Action:
    """An action that asks the world to do `command` (writes command[command] = True) and
    returns SUCCESS once all its postcondition facts hold, RUNNING before."""

    def fn(obs: Mapping[str, Any], bb: Mapping[str, Any]):
        done = jnp.all(jnp.stack([jnp.asarray(obs[p]) for p in postconditions])) \
            if postconditions else jnp.asarray(False)
        return act(jnp.where(done, SUCCESS, RUNNING), **{command: ~done})

    return Action(command.replace("_", " "), fn)


def symbolic_step(facts: Mapping[str, jax.Array], command: Mapping[str, jax.Array],
                  effects: Mapping[str, tuple[SequenceT[str], SequenceT[str]]]
                  ) -> dict[str, jax.Array]:
    """One step of a symbolic world: each commanded action whose preconditions all hold makes
    its postconditions true. `effects[command] = (preconditions, postconditions)` as fact names."""
    out = dict(facts)
    for name, (pre, post) in effects.items():
        fires = jnp.asarray(command[name])
        for p in pre:
            fires = fires & facts[p]
        for p in post:
            out[p] = out[p] | fires
    return out


def symbolic_facts(effects: Mapping[str, tuple[SequenceT[str], SequenceT[str]]]) -> list[str]:
    """Every fact named in `effects`, in first-mention order."""
    names: dict[str, None] = {}
    for pre, post in effects.values():
        names.update(dict.fromkeys([*pre, *post]))
    return list(names)


def symbolic_command(effects: Mapping[str, Any]) -> dict[str, jax.Array]:
    """The command template of a symbolic world: every action's flag, False."""
    return {name: jnp.asarray(False) for name in effects}


def symbolic_templates(effects: Mapping[str, tuple[SequenceT[str], SequenceT[str]]]
                       ) -> list[ActionTemplate]:
    """PPA action templates for a symbolic world: facts as conditions, commands as actions."""
    return [ActionTemplate(symbolic_action(name, post), tuple(fact(p) for p in pre),
                           tuple(fact(p) for p in post))
            for name, (pre, post) in effects.items()]


# ---------------------------------------------------------------- the bottle example

BOTTLE_EFFECTS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "grab_bottle": ((), ("bottle_grabbed",)),
    "remove_cap": (("bottle_grabbed",), ("cap_removed",)),
    "fill_with_water": (("cap_removed",), ("bottle_filled",)),
}
BOTTLE_FACTS = ("bottle_grabbed", "cap_removed", "bottle_filled")


def bottle_actions() -> tuple[Action, Action, Action]:
    """grab bottle, remove cap, fill with water."""
    return tuple(symbolic_action(n, post) for n, (_, post) in BOTTLE_EFFECTS.items())


def bottle_conditions() -> tuple[Condition, Condition, Condition]:
    """(bottle grabbed?), (cap removed?), (bottle filled?)."""
    return tuple(fact(f) for f in BOTTLE_FACTS)


def bottle_plain() -> Node:
    """Figure 1: ->[ grab bottle, remove cap, fill with water ]."""
    return Sequence(bottle_actions(), name="fill bottle")


def bottle_explicit() -> Node:
    """Figure 7, explicit success conditions: each action behind the condition it achieves."""
    steps = zip(bottle_conditions(), bottle_actions(), strict=True)
    return Sequence([explicit_success(c, a) for c, a in steps], name="fill bottle")


def bottle_implicit() -> Node:
    """Figure 8, implicit sequence: ?[ (filled?), ->[(cap removed?), fill], ->[(grabbed?),
    remove cap], grab bottle ]."""
    steps = list(zip(bottle_actions(), bottle_conditions(), strict=True))
    return implicit_sequence(steps, name="fill bottle")


def bottle_back_chained() -> Node:
    """Figure 9, back-chained from the goal (bottle filled?) with PPA."""
    return back_chain(fact("bottle_filled"), symbolic_templates(BOTTLE_EFFECTS))


def bottle_obs(batch: int | None = None) -> dict[str, jax.Array]:
    """The bottle world's start: nothing done (optionally for a batch of worlds)."""
    shape = () if batch is None else (batch,)
    return {f: jnp.zeros(shape, bool) for f in BOTTLE_FACTS}


def random_bottle_obs(key: jax.Array, batch: int) -> dict[str, jax.Array]:
    """Random consistent bottle worlds: each fact holds only if the one before it does."""
    stage = jax.random.randint(key, (batch,), 0, len(BOTTLE_FACTS) + 1)
    return {f: stage > i for i, f in enumerate(BOTTLE_FACTS)}


# ---------------------------------------------------------------- Figure 13

IN_RANGE = 3.5  # blocks: attack reach ("enemy in range?" is distance < 3.5)
SAFE_DISTANCE = 2.5  # blocks: "safe distance?" is distance > 2.5
KEEP = -2  # command value meaning "no change" for forward/strafe/attack


def command_template() -> dict[str, jax.Array]:
    """The command dict of docs/interfaces.md with every field at its no-change value."""
    i32, f32 = jnp.int32, jnp.float32
    return {
        "forward": jnp.asarray(KEEP, i32), "strafe": jnp.asarray(KEEP, i32),
        "attack": jnp.asarray(KEEP, i32), "jump": jnp.asarray(False),
        "slow": jnp.asarray(False), "turn": jnp.asarray(0.0, f32),
        "pitch": jnp.asarray(0.0, f32), "look_at_enemy": jnp.asarray(False),
        "turn_to_enemy": jnp.asarray(False), "look_at_target": jnp.asarray(False),
        "select": jnp.asarray(-1, i32), "craft": jnp.asarray(-1, i32),
        "place": jnp.asarray(False),
    }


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


def _command_action(name: str, status: int, **fields: Any) -> Action:
    return Action(name, lambda obs, bb: act(status, **fields))


def fight_actions() -> dict[str, Action]:
    """The 9 actions of Experiment 1 by name (trees.md: motions RUNNING, settings SUCCESS)."""
    return {
        "move forward": _command_action("move forward", RUNNING, forward=1),
        "move backward": _command_action("move backward", RUNNING, forward=-1),
        "stop move": _command_action("stop move", SUCCESS, forward=0),
        "move left": _command_action("move left", SUCCESS, strafe=-1),
        "move right": _command_action("move right", SUCCESS, strafe=1),
        "stop strafe": _command_action("stop strafe", SUCCESS, strafe=0),
        "target enemy": _command_action("target enemy", SUCCESS, look_at_enemy=True),
        "start attack": _command_action("start attack", SUCCESS, attack=1),
        "stop attack": _command_action("stop attack", SUCCESS, attack=0),
    }


def figure13(reach: float = IN_RANGE, safe: float = SAFE_DISTANCE) -> Node:
    """Figure 13, the manual fighting tree: approach, back off, stop, aim, strafe, attack."""
    c, a = fight_conditions(reach, safe), fight_actions()
    return Sequence([
        c["enemy close?"],
        Fallback([c["enemy in range?"], a["move forward"]]),
        Fallback([c["safe distance?"], a["move backward"]]),
        a["stop move"],
        Fallback([c["enemy targeted?"], a["target enemy"]]),
        a["move left"],
        a["start attack"],
    ], name="fight")


def figure13_obs() -> dict[str, jax.Array]:
    """An example (unbatched) observation with the keys Figure 13 reads."""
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

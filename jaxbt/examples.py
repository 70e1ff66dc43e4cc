"""Self-contained example trees over plain obs/command dicts (as reconstructed in trees.md).

The bottle example (Figures 1, 7, 8, 9) runs in a symbolic world of boolean facts: an action,
ticked while its preconditions hold, makes its postconditions true by the next tick. The trees
of the thesis's experiments, over the simulator's dicts, are `train.thesis`'s.
"""

from __future__ import annotations

from collections.abc import Mapping
from collections.abc import Sequence as SequenceT
from typing import Any

import jax
import jax.numpy as jnp

from jaxbt.nodes import Action, Condition, Node, Sequence, act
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

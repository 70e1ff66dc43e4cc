"""Hand-written policies over the learned nodes' own action sets (Experiment 4's bound).

`oracle_tree()` is the learned tree (Figures 41-42) with `*Movement` and `*Targeting` replaced by
rules that pick, each tick, one action of the node's action set (`spaces.house_actions`) and
issue exactly that action's command. What it achieves bounds what the learning nodes can reach
with their actions and observations: if it finishes the walls in about Manual's steps, a
learned tree that takes several times as many is bounded by its learning, not by its action
set (Table 8's steps).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxbt import RUNNING, Action, Node, Parallel, act
from sims import commands
from sims.house import towards
from train.thesis.house_leaves import AIM, GOAL, can_step_up, head_blocked
from train.thesis.spaces import house_actions

_MOVE = {a.name: i for i, a in enumerate(house_actions(targeting=False))}
_AIM = {a.name: i for i, a in enumerate(house_actions(targeting=True))}
FACING = 30.0
"""Movement's rule walks once the goal lies within this many degrees of the view (so that the
blocked sensors, which look ahead, look where it walks); beyond, it turns."""


def choose_from(name: str, actions: Sequence[Action],
                choose: Callable[[dict, dict], jax.Array]) -> Action:
    """An Action that each tick issues the command of `actions[choose(obs, bb)]`, RUNNING: a
    policy over a learning node's action set that can issue nothing else. It writes every field
    any of the actions sets, the chosen action's values and the no-op's for the fields that
    action leaves alone (a learning node leaves those as the tick had them)."""
    noop = commands.noop()

    def fn(obs, bb):
        index = choose(obs, bb)
        outs = [a.fn(obs, bb) for a in actions]
        fields = sorted({f for o in outs for f in o.command})
        command = {
            f: jnp.stack([jnp.asarray(o.command.get(f, noop[f]), jnp.asarray(noop[f]).dtype)
                          for o in outs])[index]
            for f in fields}
        return act(RUNNING, **command)

    return Action(name, fn)


def movement_choice(obs, bb) -> jax.Array:
    """Turn toward the goal while it is more than `FACING` degrees off the view; else jump a
    block ahead that a jump clears, side-step one that it does not (toward the goal's side), or
    walk the compass move nearest the goal's direction."""
    _, yaw, _ = towards(obs, bb[GOAL][:3])
    blocked = obs["blocked"][0] | head_blocked(obs)
    jump = blocked & can_step_up(obs) & ~head_blocked(obs)
    walk = jnp.where(yaw > 22.5, _MOVE["move NE"],
                     jnp.where(yaw < -22.5, _MOVE["move NW"], _MOVE["move N"]))
    side = jnp.where(yaw >= 0, _MOVE["move E"], _MOVE["move W"])
    step = jnp.where(jump, _MOVE["jump"], jnp.where(blocked, side, walk))
    turn = jnp.where(yaw < 0, _MOVE["turn left"], _MOVE["turn right"])
    return jnp.where(jnp.abs(yaw) > FACING, turn, step)


def targeting_choice(obs, bb) -> jax.Array:
    """Turn (or pitch) toward the face along its larger angle, a step of the node's turn a tick;
    no-op when aimed."""
    yaw, pitch = obs["face_yaw"], obs["face_pitch"]
    turn = jnp.where(yaw < 0, _AIM["turn left"], _AIM["turn right"])
    tilt = jnp.where(pitch < 0, _AIM["pitch up"], _AIM["pitch down"])
    choice = jnp.where(jnp.abs(yaw) >= jnp.abs(pitch), turn, tilt)
    return jnp.where((yaw == 0) & (pitch == 0), _AIM["no-op"], choice)


def oracle_movement() -> Action:
    return choose_from("oracle Movement", house_actions(targeting=False), movement_choice)


def oracle_targeting() -> Action:
    return choose_from("oracle Targeting", house_actions(targeting=True), targeting_choice)


def oracle_tree() -> Node:
    """The learned tree's plan beside the two rules, in the learning nodes' places."""
    from train.thesis.exp4 import on_marker, plan

    return Parallel([plan(True), on_marker(GOAL, oracle_movement(), "move"),
                     on_marker(AIM, oracle_targeting(), "aim")], threshold=1,
                    name="Oracle house")


def measure_bound(out_dir: str | Path | None = None, house: str = "walls",
                  missions: int = 25, max_steps: int = 12_000, seed: int = 0,
                  command: str | None = None) -> dict[str, Any]:
    """Oracle and Manual on the missions of `exp4.run_experiment(seed=seed)`'s table: each
    row's Table 8 figures, and the steps of both on the missions both finish (paired, so the
    ratio compares like with like). Written to `out_dir/table.json` when given."""
    from train.thesis import exp4

    env = exp4.worlds(house)
    key = exp4.eval_key(seed)
    evals = {name: exp4.evaluate(exp4.compile_house(tree, env), {}, env, missions, key,
                                 max_steps)
             for name, tree in (("Oracle", oracle_tree()), ("Manual", exp4.manual_tree()))}
    both = evals["Oracle"].finished & evals["Manual"].finished
    paired = {name: float(np.mean(e.steps[both])) if both.any() else None
              for name, e in evals.items()}
    result = {
        "meta": {"house": house, "missions": missions, "eval_max_steps": max_steps,
                 "seed": seed, "command": command},
        "rows": [exp4.house_row(name, house, [e]) for name, e in evals.items()],
        "paired": {"missions": int(both.sum()), "mean_steps": paired,
                   "oracle_over_manual": None if not both.any()
                   else paired["Oracle"] / paired["Manual"]},
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "table.json").write_text(json.dumps(result, indent=1))
    return result


__all__ = ["choose_from", "measure_bound", "movement_choice", "oracle_movement", "oracle_targeting",
           "oracle_tree", "targeting_choice"]

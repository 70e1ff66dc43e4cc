"""Figure 13 (Experiment 1's manual tree, trees.md's order) against its logic written as plain
Python, its leaves, and the random observation makers (moved from tests/jaxbt/test_examples.py)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbt
from jaxbt.status import FAILURE, RUNNING, SUCCESS
from sims import commands
from sims.commands import KEEP
from train.thesis.exp1 import figure13
from train.thesis.leaves import fight_actions, figure13_obs, random_figure13_obs

BATCH = 256


def figure13_by_hand(close: bool, distance: float, targeted: bool, reach: float, safe: float):
    """(status, forward, strafe, attack, look_at_enemy) of one Figure 13 tick."""
    if not close:
        return FAILURE, KEEP, KEEP, KEEP, False
    if not distance < reach:
        return RUNNING, 1, KEEP, KEEP, False
    if not distance > safe:
        return RUNNING, -1, KEEP, KEEP, False
    return SUCCESS, 0, -1, 1, not targeted


@pytest.fixture(scope="module", params=[(3.5, 2.5), (5.0, 1.0)], ids=["thesis", "custom"])
def fight(request):
    reach, safe = request.param
    bt = jaxbt.compile(figure13(reach, safe), obs=figure13_obs(),
                       command=commands.noop())
    tick = jax.jit(jax.vmap(bt.tick, in_axes=(None, 0, 0, 0)))
    return bt, tick, reach, safe


def test_figure13_matches_its_logic(fight):
    bt, tick, reach, safe = fight
    obs = random_figure13_obs(jax.random.key(0), BATCH)
    states = jax.vmap(bt.init)(jax.random.split(jax.random.key(1), BATCH))
    out = tick({}, states, obs, jax.random.split(jax.random.key(2), BATCH))
    o = {k: np.asarray(v).tolist() for k, v in obs.items()}
    got = zip(*(np.asarray(x).tolist() for x in (
        out.status, out.command["forward"], out.command["strafe"], out.command["attack"],
        out.command["look_at_enemy"])), strict=True)
    for w, row in enumerate(got):
        want = figure13_by_hand(o["enemy_close"][w], o["enemy_distance"][w],
                                o["enemy_targeted"][w], reach, safe)
        assert row == want, (w, {k: v[w] for k, v in o.items()})
    # fields no Figure 13 action writes keep their no-change values
    template = commands.noop()
    for k in ("jump", "turn", "select", "place"):
        assert np.all(np.asarray(out.command[k]) == np.asarray(template[k]))


def test_random_obs_reach_every_node(fight):
    bt, tick, _, _ = fight
    obs = random_figure13_obs(jax.random.key(3), 4096)
    states = jax.vmap(bt.init)(jax.random.split(jax.random.key(1), 4096))
    out = tick({}, states, obs, jax.random.split(jax.random.key(2), 4096))
    assert np.asarray(out.trace.ticked).any(axis=0).all()
    assert obs["enemy_distance"].dtype == jnp.float32 and obs["enemy_close"].dtype == bool
    same = random_figure13_obs(jax.random.key(3), 4096)
    assert all(np.array_equal(obs[k], same[k]) for k in obs)


def test_command_template_has_the_interface_fields():
    """The leaves' command template is the simulator's `noop()`."""
    template = commands.noop()
    assert set(template) == {"forward", "strafe", "attack", "jump", "slow", "turn", "pitch",
                             "look_at_enemy", "turn_to_enemy", "look_at_target", "select",
                             "craft", "place"}
    assert int(template["forward"]) == KEEP and template["turn"].dtype == jnp.float32


def test_fight_actions_write_what_trees_md_says():
    expected = {"move forward": (RUNNING, {"forward": 1}),
                "move backward": (RUNNING, {"forward": -1}),
                "stop move": (SUCCESS, {"forward": 0}), "move left": (SUCCESS, {"strafe": -1}),
                "move right": (SUCCESS, {"strafe": 1}), "stop strafe": (SUCCESS, {"strafe": 0}),
                "target enemy": (SUCCESS, {"look_at_enemy": True}),
                "start attack": (SUCCESS, {"attack": 1}), "stop attack": (SUCCESS, {"attack": 0})}
    actions = fight_actions()
    assert set(actions) == set(expected)
    for name, (status, fields) in expected.items():
        result = actions[name].fn(figure13_obs(), {})
        assert int(result.status) == status and result.command == fields

"""The thesis's example trees: Figure 13 against its logic written as plain Python, the bottle
trees in the symbolic world, and the random observation makers."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbt
from jaxbt import examples
from jaxbt.status import FAILURE, RUNNING, SUCCESS

BATCH = 256
KEEP = -2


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
    bt = jaxbt.compile(examples.figure13(reach, safe), obs=examples.figure13_obs(),
                       command=examples.command_template())
    tick = jax.jit(jax.vmap(bt.tick, in_axes=(None, 0, 0, 0)))
    return bt, tick, reach, safe


def test_figure13_matches_its_logic(fight):
    bt, tick, reach, safe = fight
    obs = examples.random_figure13_obs(jax.random.key(0), BATCH)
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
    template = examples.command_template()
    for k in ("jump", "turn", "select", "place"):
        assert np.all(np.asarray(out.command[k]) == np.asarray(template[k]))


def test_random_obs_reach_every_node(fight):
    bt, tick, _, _ = fight
    obs = examples.random_figure13_obs(jax.random.key(3), 4096)
    states = jax.vmap(bt.init)(jax.random.split(jax.random.key(1), 4096))
    out = tick({}, states, obs, jax.random.split(jax.random.key(2), 4096))
    assert np.asarray(out.trace.ticked).any(axis=0).all()
    assert obs["enemy_distance"].dtype == jnp.float32 and obs["enemy_close"].dtype == bool
    same = examples.random_figure13_obs(jax.random.key(3), 4096)
    assert all(np.array_equal(obs[k], same[k]) for k in obs)


def test_command_template_has_the_interface_fields():
    template = examples.command_template()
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
    actions = examples.fight_actions()
    assert set(actions) == set(expected)
    for name, (status, fields) in expected.items():
        result = actions[name].fn(examples.figure13_obs(), {})
        assert int(result.status) == status and result.command == fields


BOTTLE_TREES = {
    "plain": examples.bottle_plain,
    "explicit": examples.bottle_explicit,
    "implicit": examples.bottle_implicit,
    "back_chained": examples.bottle_back_chained,
}


@pytest.fixture(scope="module")
def bottle_runs():
    """Each bottle tree scanned 5 ticks in the symbolic world over every start stage."""
    stages = jnp.arange(4)
    start = {f: stages > i for i, f in enumerate(examples.BOTTLE_FACTS)}
    command = examples.symbolic_command(examples.BOTTLE_EFFECTS)
    runs = {}
    for name, make in BOTTLE_TREES.items():
        bt = jaxbt.compile(make(), obs=examples.bottle_obs(), command=command)

        def world_tick(carry, _, bt=bt):
            state, facts = carry
            out = jax.vmap(bt.tick, in_axes=(None, 0, 0, None))({}, state, facts,
                                                                jax.random.key(0))
            nxt = examples.symbolic_step(facts, out.command, examples.BOTTLE_EFFECTS)
            return (out.state, nxt), (facts, out.command, out.trace.ticked)

        states = jax.vmap(bt.init)(jax.random.split(jax.random.key(0), 4))
        _, ys = jax.jit(lambda s, f: jax.lax.scan(world_tick, (s, f), None, length=5))(
            states, start)
        runs[name] = (bt, ys)
    return runs


@pytest.mark.parametrize("name", list(BOTTLE_TREES))
def test_bottle_trees_fill_the_bottle(bottle_runs, name):
    _, (facts, _, _) = bottle_runs[name]
    filled = np.asarray(facts["bottle_filled"])  # (ticks, stages)
    for stage in range(4):  # one tick per missing step
        assert filled[:, stage].any() and int(np.argmax(filled[:, stage])) == 3 - stage


@pytest.mark.parametrize("name", ["explicit", "implicit", "back_chained"])
def test_success_conditions_skip_actions_already_achieved(bottle_runs, name):
    """With explicit success conditions no action is ticked once its effect holds; the plain
    Figure 1 tree re-ticks grab bottle even when the bottle is held."""
    bt, (facts, _, ticked) = bottle_runs[name]
    post = {"grab bottle": "bottle_grabbed", "remove cap": "cap_removed",
            "fill with water": "bottle_filled"}
    for info in bt.nodes:
        if info.name in post:
            was_ticked = np.asarray(ticked[..., info.index])
            assert not np.any(was_ticked & np.asarray(facts[post[info.name]])), info.path
    plain_bt, (pfacts, _, pticked) = bottle_runs["plain"]
    grab = next(i.index for i in plain_bt.nodes if i.name == "grab bottle")
    assert np.any(np.asarray(pticked[..., grab]) & np.asarray(pfacts["bottle_grabbed"]))


def test_symbolic_step_fires_only_with_preconditions():
    effects = examples.BOTTLE_EFFECTS
    facts = {f: jnp.asarray(False) for f in examples.BOTTLE_FACTS}
    command = {k: jnp.asarray(True) for k in effects}
    once = examples.symbolic_step(facts, command, effects)
    assert {k: bool(v) for k, v in once.items()} == {
        "bottle_grabbed": True, "cap_removed": False, "bottle_filled": False}
    idle = examples.symbolic_step(once, examples.symbolic_command(effects), effects)
    assert {k: bool(v) for k, v in idle.items()} == {k: bool(v) for k, v in once.items()}


def test_random_bottle_obs_are_consistent():
    obs = examples.random_bottle_obs(jax.random.key(0), 512)
    grabbed, removed, filled = (np.asarray(obs[f]) for f in examples.BOTTLE_FACTS)
    assert not np.any(removed & ~grabbed) and not np.any(filled & ~removed)
    assert filled.any() and (~grabbed).any()

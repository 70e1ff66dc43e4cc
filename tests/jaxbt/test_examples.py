"""The self-contained example trees: the bottle trees in the symbolic world and the random
observation makers (Figure 13's tests are tests/train/test_figure13.py)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbt
from jaxbt import examples

BATCH = 256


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

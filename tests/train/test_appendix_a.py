"""Appendix A (issue 16): Figure 45's *GatherOrBuild over Experiment 4's learned sub-trees. The
children report progress as SUCCESS on hand-made observations, *Movement's reward follows the
chosen child, the regimes' learners are set up as they say, and a tiny run writes the table."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbt import FAILURE, RUNNING, SUCCESS
from sims import constants
from sims.constants import Item
from train.nodes.rewards import NodeTrace
from train.thesis import appendix_a as appx
from train.thesis import exp4
from train.thesis.budgets import ExperimentError
from train.thesis.house_leaves import gather_goal


@pytest.fixture(scope="module")
def env():
    return exp4.worlds(appx.HOUSE)


@pytest.fixture(scope="module")
def reset(env):
    """The house's reset, compiled once (op by op it costs as much as compiling it)."""
    return jax.jit(env.reset)


def _fixed(choice_key):
    def policy(params, obs_vec, mask, key):
        return jnp.asarray(params[choice_key], jnp.int32), {}
    return policy


@pytest.fixture(scope="module")
def nested(env):
    """The nested tree (options) with *GatherOrBuild's choice from the parameters."""
    policies = {appx.PARENT: _fixed("c"), exp4.MOVEMENT: _fixed("a"),
                exp4.TARGETING: _fixed("a")}
    tree = appx.compile_nested(env, memory=True, policies=policies)
    paths = tree.paths
    index = {name: next(i for i, p in enumerate(paths) if p.endswith(name))
             for name in ("Gather (timed)", "Build (timed)", appx.PARENT)}

    @jax.jit
    def tick(choice, state, obs):
        params = {appx.PARENT: {"c": choice}, exp4.MOVEMENT: {"a": 0},
                  exp4.TARGETING: {"a": 0}}
        return tree.tick(params, state, obs, jax.random.key(0))
    return tree, tick, index


def _obs(obs, logs=0, planks=0, blocks_left=None):
    inv = np.zeros(constants.N_ITEMS, np.int32)
    inv[Item.LOG], inv[Item.PLANKS] = logs, planks
    out = dict(obs, inventory=jnp.asarray(inv))
    if blocks_left is not None:
        out["blocks_left"] = jnp.asarray(blocks_left, obs["blocks_left"].dtype)
    return out


def test_children_report_progress(reset, nested):
    tree, tick, index = nested
    obs, _ = reset(jax.random.key(1))
    left = int(obs["blocks_left"])
    status = lambda out, name: int(out.trace.status[index[name]])  # noqa: E731
    # Build with nothing held: it can neither place nor craft, so it fails (Table 9's -10)
    out = tick(appx.BUILD, tree.init(), _obs(obs))
    assert status(out, "Build (timed)") == int(FAILURE)
    assert status(out, appx.PARENT) == int(FAILURE)
    # Gather runs while no log came in; a log gained since last tick is its SUCCESS
    out = tick(appx.GATHER, out.state, _obs(obs))
    assert status(out, "Gather (timed)") == int(RUNNING)
    held = int(out.trace.learning[appx.PARENT].action)
    out = tick(appx.BUILD, out.state, _obs(obs, logs=1))
    assert held == appx.GATHER and int(out.trace.learning[appx.PARENT].action) == appx.GATHER
    assert status(out, "Gather (timed)") == int(SUCCESS)  # held as an option, then returned
    # Build with planks runs (select, move, aim, place); a block placed is its SUCCESS
    out = tick(appx.BUILD, out.state, _obs(obs, planks=10, logs=1))
    assert status(out, "Build (timed)") == int(RUNNING)
    out = tick(appx.BUILD, out.state, _obs(obs, planks=9, logs=1, blocks_left=left - 1))
    assert status(out, "Build (timed)") == int(SUCCESS)


def test_movement_reward_heads_for_the_chosen_childs_goal(reset):
    obs, _ = reset(jax.random.key(2))
    after = dict(obs, agent_position=obs["agent_position"] + jnp.asarray([0.5, 0.0, 0.3]))

    def trace(choice):
        lt = type("L", (), {"action": jnp.asarray(choice)})
        return NodeTrace(jnp.asarray(True), jnp.asarray(RUNNING), jnp.asarray(0),
                         type("T", (), {"learning": {appx.PARENT: lt}}))

    for choice, goal in ((appx.GATHER, np.asarray(gather_goal(obs))),
                         (appx.BUILD, np.asarray(obs["target_stand"]))):
        d0 = np.linalg.norm(goal[:3] - np.asarray(obs["agent_position"]))
        d1 = np.linalg.norm(goal[:3] - np.asarray(after["agent_position"]))
        want = -0.5 + 25.0 * (d0 - d1)
        got = float(appx.movement_reward(obs, after, trace(choice)))
        assert got == pytest.approx(want, rel=1e-5, abs=1e-4)


def test_regimes_set_up_their_learners():
    tick = appx.regime_setup("together_tick", "tiny")
    option = appx.regime_setup("together_option", "tiny")
    assert tick.learners[appx.PARENT].credit == "tick"
    assert option.learners[appx.PARENT].credit == "option"
    parent = lambda s: next(n for n in _walk(s.tree) if n.name == appx.PARENT)  # noqa: E731
    assert not parent(tick).memory and parent(option).memory
    staged = appx.regime_setup("staged", "tiny", {exp4.MOVEMENT: None, exp4.TARGETING: None})
    assert staged.learners[exp4.MOVEMENT].frozen and staged.learners[exp4.TARGETING].frozen
    assert not staged.learners[appx.PARENT].frozen
    with pytest.raises(ExperimentError, match="pre-trained"):
        appx.regime_setup("staged", "tiny")
    with pytest.raises(ExperimentError, match="unknown regime"):
        appx.regime_setup("together", "tiny")
    # the parent learns from its 1000th transition on at every budget (one per option with
    # option credit), however many world ticks the house DQN's own setting waits for
    for budget in ("tiny", "quick", "full"):
        starts = appx.regime_setup("together_option", budget).learners[appx.PARENT].algorithm
        assert starts.learning_starts <= appx.PARENT_LEARNING_STARTS
    assert exp4.house_dqn(appx.budget_of("quick")).learning_starts > appx.PARENT_LEARNING_STARTS


def _walk(node):
    yield node
    for c in node.children:
        yield from _walk(c)


@pytest.mark.slow
def test_a_tiny_run_writes_one_row_per_regime_and_seed(tmp_path):
    rows = appx.run_experiment(tmp_path, budget="tiny", seeds=1, missions=2, progress=False,
                               max_steps=100)
    table = json.loads((tmp_path / "table.json").read_text())
    assert [(r["regime"], r["seed"]) for r in table["rows"]] == [
        (r, 0) for r in appx.REGIMES]
    ticks = {r["regime"]: r["total_ticks"] for r in rows}
    assert len(set(ticks.values())) == 1  # staged counts its pre-training in the same budget
    for r in table["rows"]:
        assert 0.0 <= r["finished"] <= 1.0 and r["missions"] == 2
    assert [s["regime"] for s in table["summary"]] == list(appx.REGIMES)
    assert (tmp_path / "table.md").exists()

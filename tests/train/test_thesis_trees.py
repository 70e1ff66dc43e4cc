"""Experiment 1's trees on the real simulator's observation and command dicts."""

from __future__ import annotations

import gymnasium.spaces as spaces
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sims
from jaxbt import LearningAction, action_space, flatten_observation, observation_space
from sims.commands import KEEP
from train.thesis import exp1 as ex
from train.thesis.leaves import ThesisTreeError, compile_fight_tree
from train.thesis.spaces import actions


@pytest.fixture(scope="module")
def scenario():
    return sims.make_scenario("skeleton_arena")


@pytest.fixture(scope="module")
def start_world(scenario):
    params, static = scenario
    return jax.jit(sims.reset, static_argnums=2)(jax.random.key(0), params, static)


@pytest.fixture(scope="module")
def real_obs(scenario, start_world):
    return jax.jit(sims.observe)(start_world, scenario[0])


def _node(tree) -> LearningAction:
    return tree.children[1]


@pytest.mark.parametrize("obs_name, size", [("3 obs", 6), ("5 obs", 12), ("continuous", 1),
                                            ("4 obs continuous", 9)])
def test_observation_sizes(obs_name, size):
    # conditions are one-hot pairs, the two motion settings one-hot triples, distance one float
    node = _node(ex.learning_tree(obs_name, "9 actions"))
    assert observation_space(node).shape == (size,)


@pytest.mark.parametrize("act_name, space", [
    ("9 actions", spaces.Discrete(9)), ("8 move", spaces.Discrete(12)),
    ("8 move stop", spaces.Discrete(12)), ("multi", spaces.MultiDiscrete([3, 3, 4]))])
def test_action_spaces(act_name, space):
    assert action_space(_node(ex.learning_tree("5 obs", act_name))) == space


def test_unknown_names_are_refused():
    with pytest.raises(ThesisTreeError, match="observation set 'six obs'"):
        ex.learning_tree("six obs")
    with pytest.raises(ThesisTreeError, match="action set '7 moves'"):
        ex.learning_tree("5 obs", "7 moves")


def test_five_obs_encoding_of_a_real_observation(real_obs):
    node = _node(ex.learning_tree("5 obs"))
    obs = {**real_obs, "forward_state": jnp.int32(-1), "strafe_state": jnp.int32(1),
           "enemy_distance": jnp.float32(3.0), "enemy_targeted": jnp.asarray(True)}
    values = [f.fn(obs, None) for f in node.observation]
    vec = np.asarray(flatten_observation(node, values))
    # in range (3 < 3.5): [0, 1]; safe (3 > 2.5): [0, 1]; targeted: [0, 1];
    # forward -1 -> first of three; strafe +1 -> last of three
    np.testing.assert_array_equal(vec, [0, 1, 0, 1, 0, 1, 1, 0, 0, 0, 0, 1])


def test_continuous_distance_is_clipped_and_scaled(real_obs):
    node = _node(ex.learning_tree("continuous"))
    for d, want in [(0.0, -1.0), (10.0, 0.0), (100.0, 1.0)]:
        obs = {**real_obs, "enemy_distance": jnp.float32(d)}
        vec = flatten_observation(node, [f.fn(obs, None) for f in node.observation])
        np.testing.assert_allclose(np.asarray(vec), [want], atol=1e-6)


def _choice_policy(params, obs, mask, key):
    """The action is whatever the node's parameters say: one compiled tick serves every choice."""
    return jnp.asarray(params, jnp.int32), {}


SIM_STEP = jax.jit(sims.step)
"""One world's step, compiled once for every command below (the sims tests jit the same
function, so a warm compilation cache serves them all)."""


@pytest.mark.parametrize("act_name", ["9 actions", "8 move stop", "multi"])
def test_learning_tree_ticks_on_the_sim_and_writes_the_chosen_action(scenario, start_world,
                                                                     real_obs, act_name):
    params, static = scenario
    tree = ex.learning_tree("5 obs", act_name)
    groups = actions(act_name)
    multi = act_name == "multi"
    choices = [(0, 0, 0), (2, 1, 3), (1, 2, 2)] if multi else list(range(len(groups)))
    bt = compile_fight_tree(tree, params, static, {ex.FIGHT_NODE: _choice_policy})
    # every choice in one jitted call: the choice is a traced policy parameter, not a constant
    tick = jax.jit(jax.vmap(bt.tick, in_axes=(0, None, None, None)))
    outs = tick({ex.FIGHT_NODE: jnp.asarray(choices, jnp.int32)}, bt.init(), real_obs,
                jax.random.key(1))
    assert set(outs.command) == set(sims.commands.noop())
    for j, choice in enumerate(choices):
        out = jax.tree.map(lambda x, j=j: x[j], outs)
        assert bool(out.trace.learning[ex.FIGHT_NODE].ticked)
        np.testing.assert_array_equal(np.asarray(out.trace.learning[ex.FIGHT_NODE].action),
                                      np.asarray(choice))
        # the expected command: the chosen actions' writes composed left to right
        chosen = ([g[i] for g, i in zip(groups, choice, strict=True)] if multi
                  else [groups[choice]])
        want = dict(sims.commands.noop())
        for a in chosen:
            result = a.fn(real_obs, None)
            want.update({k: v for k, v in result.command.items()})
        for k, v in want.items():
            np.testing.assert_array_equal(np.asarray(out.command[k]), np.asarray(v),
                                          err_msg=f"{choice} {k}")
        # the simulator accepts the command the tree wrote
        assert int(SIM_STEP(start_world, out.command, params).tick) == 1


def test_eight_move_stop_always_sets_both_motions():
    for a in actions("8 move stop"):
        cmd = a.fn({}, None).command
        assert int(cmd["forward"]) != KEEP and int(cmd["strafe"]) != KEEP, a.name
    kept = [a.name for a in actions("8 move") if int(a.fn({}, None).command.get(
        "forward", KEEP)) == KEEP]
    assert kept == ["target enemy", "start attack", "stop attack"]


def test_idle_tree_does_not_tick_the_node_when_no_enemy(scenario, real_obs):
    params, static = scenario
    bt = compile_fight_tree(ex.learning_tree(), params, static)
    out = jax.jit(bt.tick)(None, bt.init(), {**real_obs, "enemy_close": jnp.asarray(False)},
                           jax.random.key(0))
    assert not bool(out.trace.learning[ex.FIGHT_NODE].ticked)
    assert int(out.command["forward"]) == KEEP


@pytest.fixture(scope="module")
def manual_tick(scenario):
    """Figure 13's tick from the initial state, jitted once for every case below."""
    bt = compile_fight_tree(ex.manual_tree(), *scenario)
    return jax.jit(lambda obs, key: bt.tick(None, bt.init(), obs, key))


@pytest.mark.parametrize("distance, targeted, want", [
    # far, not aimed: aim and walk forward (RUNNING stops the sequence there)
    (8.0, False, dict(look_at_enemy=True, forward=1, strafe=KEEP, attack=KEEP)),
    # in range, aimed: stop, strafe left, attack
    (3.0, True, dict(look_at_enemy=False, forward=0, strafe=-1, attack=1)),
    # too close: back off
    (2.0, True, dict(look_at_enemy=False, forward=-1, strafe=KEEP, attack=KEEP)),
])
def test_manual_tree_commands(manual_tick, real_obs, distance, targeted, want):
    obs = {**real_obs, "enemy_distance": jnp.float32(distance),
           "enemy_targeted": jnp.asarray(targeted), "enemy_close": jnp.asarray(True)}
    out = manual_tick(obs, jax.random.key(0))
    for k, v in want.items():
        assert out.command[k].item() == v, k


def test_5_obs_reads_what_the_sim_env_vector_reads(real_obs):
    """Table 1's "5 obs" (moved from tests/sims/test_env.py, where sims.env held a vector copy):
    the thesis's features pick the same entries out of the observation dict as the simulator
    env's default vector does."""
    from sims.env import FIGHT_OBSERVATION
    from train.thesis.spaces import observation

    by_name = dict(zip(FIGHT_OBSERVATION.names, np.asarray(FIGHT_OBSERVATION(real_obs)),
                       strict=True))
    five = [float(np.asarray(f.fn(real_obs, None))) for f in observation("5 obs")]
    assert len(five) == 5
    np.testing.assert_allclose(five, [by_name["enemy in range?"], by_name["safe distance?"],
                                      by_name["enemy targeted?"], by_name["forward state"],
                                      by_name["strafe state"]])

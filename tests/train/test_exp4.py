"""Experiment 4: the house trees' figures on hand-made observations, Table 7's rewards, and the
learned tree's two nodes trained in one rollout."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims import constants
from sims.constants import Block, Item, Recipe
from train.nodes.rewards import NodeTrace
from train.nodes.trainer import make_tree_trainer
from train.thesis import exp4
from train.thesis.house_leaves import FORGET_LOG, GOAL, LOG
from train.thesis.rewards import movement_reward, targeting_reward


@pytest.fixture(scope="module")
def env():
    return exp4.worlds("walls")


@pytest.fixture(scope="module")
def manual(env):
    tree = exp4.compile_house(exp4.manual_tree(), env)
    return tree, jax.jit(lambda state, obs: tree.tick({}, state, obs, jax.random.key(0)))


def _obs(env, **fields):
    obs = dict(env.example_obs())
    obs.update(target_exists=jnp.asarray(True), target_cell=jnp.asarray([10, 4, 10]),
               target_block=jnp.asarray(int(Block.PLANKS)), blocks_left=jnp.asarray(31),
               face_distance=jnp.asarray(100.0), target_xz_distance=jnp.asarray(10.0),
               nearest_log_cell=jnp.asarray([3, 4, 3]), nearest_log_found=jnp.asarray(True),
               nearest_log_distance=jnp.asarray(9.0), agent_position=jnp.asarray([12.5, 4., 5.]))
    for k, v in fields.items():
        obs[k] = jnp.asarray(v, obs[k].dtype).reshape(obs[k].shape)
    return obs


def _inventory(**items):
    inv = np.zeros(constants.N_ITEMS, np.int32)
    for name, n in items.items():
        inv[Item[name.upper()]] = n
    return inv


def _entry(tree, state, name):
    del tree
    return state.blackboard[name], state.known[name]


def test_finds_remembers_and_forgets_a_log(env, manual):
    tree, tick = manual
    out = tick(tree.init(), _obs(env))  # no logs held, a log seen 9 blocks away
    value, known = _entry(tree, out.state, LOG)
    assert bool(known) and value.tolist() == [3, 4, 3]
    state = out.state
    obs = _obs(env, nearest_log_found=False)
    for _ in range(FORGET_LOG):
        out = tick(state, obs)  # the known log: move toward it
        state = out.state
    assert not bool(_entry(tree, state, LOG)[1])  # forgotten FORGET_LOG ticks after Find


def test_gathers_a_log_it_sees(env, manual):
    tree, tick = manual
    near = tick(tree.init(), _obs(env, nearest_log_in_reach=True, nearest_log_distance=2.0,
                                  nearest_log_yaw=10.0, nearest_log_pitch=-5.0))
    assert int(near.command["attack"]) == 1 and int(near.command["forward"]) == 0
    assert float(near.command["turn"]) == pytest.approx(10.0)
    pos = np.zeros((constants.N_ITEMS, 3), np.float32)
    pos[Item.LOG] = (12.5, 4.0, 7.0)
    drop = np.zeros(constants.N_ITEMS, bool)
    drop[Item.LOG] = True
    out = tick(tree.init(), _obs(env, drop_near=drop, drop_position=pos, agent_yaw=0.0))
    goal, known = _entry(tree, out.state, GOAL)
    assert bool(known) and goal[:3].tolist() == [12.5, 4.0, 7.0]
    assert int(out.command["forward"]) == 1 and int(out.command["attack"]) == 0


def test_crafts_a_door_from_six_planks(env, manual):
    tree, tick = manual
    out = tick(tree.init(), _obs(env, inventory=_inventory(planks=6, log=9)))
    assert int(out.command["craft"]) == Recipe.DOOR
    out = tick(tree.init(), _obs(env, inventory=_inventory(planks=2, log=9)))
    assert int(out.command["craft"]) == Recipe.PLANKS


def test_places_at_the_target(env, manual):
    tree, tick = manual
    inv = _inventory(planks=40, door=3)
    out = tick(tree.init(), _obs(env, inventory=inv, selected=int(Item.PLANKS),
                                 target_xz_distance=0.2, agent_pitch=0.0))
    assert bool(out.command["place"]) and bool(out.command["jump"])
    assert float(out.command["pitch"]) == pytest.approx(constants.TURN_LIMIT)  # looking down
    far = tick(tree.init(), _obs(env, inventory=inv, selected=int(Item.PLANKS),
                                 target_xz_distance=1.0))
    assert not bool(far.command["place"]) and bool(far.command["slow"])  # close: slowly


def test_places_a_block_on_the_face_it_aims_at(env):
    """The simulator places the selected block against the aimed face: aim the learned Place's
    way (the face of `sims.house`) from the start of a real world and place."""
    obs, world = env.reset(jax.random.key(3))
    world = world.replace(agent=world.agent.replace(
        pos=jnp.asarray([10.5, float(obs["target_cell"][1]), 8.6], jnp.float32),
        inventory=world.agent.inventory.at[Item.PLANKS].set(5),
        selected=jnp.asarray(int(Item.PLANKS), world.agent.selected.dtype)))
    from sims.commands import make
    for _ in range(12):  # turn and pitch onto the face's centre
        cmd = make(turn=jnp.clip(obs["face_yaw"], -30, 30), pitch=jnp.clip(obs["face_pitch"],
                                                                             -30, 30))
        obs, world, *_ = env.step(jax.random.key(0), world, cmd)
    assert bool(obs["target_aimed"])
    left = int(obs["blocks_left"])
    obs, world, *_ = env.step(jax.random.key(0), world, make(place=True))
    assert int(obs["blocks_left"]) == left - 1


def _trace():
    return NodeTrace(jnp.asarray(True), jnp.asarray(1), jnp.asarray(0), None)


def test_movement_reward_is_table7(env):
    obs = _obs(env, inventory=_inventory(planks=40, door=3), agent_position=[10.5, 4.0, 4.5])
    nxt = dict(obs, agent_position=jnp.asarray([10.5, 4.0, 5.5]))  # one block nearer p
    d0 = np.linalg.norm([0.0, 0.5, 6.0])
    d1 = np.linalg.norm([0.0, 0.5, 5.0])
    assert float(movement_reward(obs, nxt, _trace())) == pytest.approx(-0.5 + 25 * (d0 - d1),
                                                                       rel=1e-5)
    assert float(movement_reward(obs, obs, _trace())) == pytest.approx(-0.5)


def test_targeting_reward_is_table7(env):
    base = _obs(env, face_distance=2.0, agent_position=[12.5, 4.0, 5.0])
    on = dict(base, target_aimed=jnp.asarray(True))
    far = dict(base, face_distance=jnp.asarray(4.5))
    assert float(targeting_reward(base, base, _trace())) == pytest.approx(-0.5)
    assert float(targeting_reward(base, on, _trace())) == pytest.approx(999.5)
    assert float(targeting_reward(base, far, _trace())) == pytest.approx(-3000.5)
    inside = dict(on, agent_position=jnp.asarray([10.5, 4.0, 10.5]))  # standing in the cell
    assert float(targeting_reward(base, inside, _trace())) == pytest.approx(-0.5)


def test_learned_tree_trains_both_nodes_in_one_rollout(env):
    """One TreeLearningSetup with two NodeLearners: each node gets only its own ticks."""
    setup = exp4.learning_setup("tiny")
    assert set(setup.learners) == {exp4.MOVEMENT, exp4.TARGETING}
    trainer = make_tree_trainer(setup)
    state = trainer.init(jax.random.key(0))
    params = trainer.act_params(state.params, {n: 1.0 for n in trainer.learners})
    _, (emitted, _) = trainer.rollout.run(params, state.carry, state.pool, jax.random.key(1))
    move = np.asarray(emitted[exp4.MOVEMENT].valid)
    assert move.any()
    both = move & np.asarray(emitted[exp4.TARGETING].valid)
    # both may act in one tick only where the plan set the goal and the aim: it never does
    assert not both.any()

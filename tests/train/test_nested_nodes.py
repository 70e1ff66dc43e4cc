"""Nested learning nodes trained together (issue 16): a learning control node *P over two
children that are learning nodes *A and *B, all trained in one rollout. Each gets exactly its
own transitions (*A only on the ticks *P chose it, with *A's reward), and all three learn their
known answers at once: *P picks *B (+-5), *A picks 0 (+-1), *B picks 1 (+-10)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_two_nodes import DQN, RIGHT, echo_world, node, reward_of

from jaxbt import Condition, LearningControl
from train.nodes.learners import NodeLearner
from train.nodes.trainer import TreeConfig, TreeLearningSetup, make_tree_trainer, train_tree

PARENT_RIGHT, PARENT_SCALE = 1, 5.0
CONFIG = TreeConfig(num_worlds=16, rollout_steps=8, total_steps=16 * 8 * 30,
                    updates_per_call=10, pool_size=16)


def parent_reward(obs, next_obs, trace):
    del obs, next_obs
    return PARENT_SCALE * jnp.where(trace.action == PARENT_RIGHT, 1.0, -1.0)


def _setup(credit: str) -> TreeLearningSetup:
    zone = Condition("zone?", lambda obs, bb: obs["zone"])
    tree = LearningControl("P", [node("A"), node("B")], observation=[zone],
                           memory=credit == "option")
    learners = {n: NodeLearner(DQN, reward_of(n)) for n in ("A", "B")}
    learners["P"] = NodeLearner(DQN, parent_reward, credit=credit)
    return TreeLearningSetup(tree, echo_world(), learners, CONFIG)


@pytest.mark.parametrize("credit", ["tick", "option"])
def test_nested_nodes_get_only_their_own_transitions(credit):
    trainer = make_tree_trainer(_setup(credit))
    state = jax.jit(trainer.init)(jax.random.key(0))
    params = trainer.act_params(state.params, {"A": 1.0, "B": 1.0, "P": 1.0})  # random
    _, (emitted, _) = jax.jit(trainer.rollout.run)(params, state.carry, state.pool,
                                                   jax.random.key(1))
    valid = {n: np.asarray(emitted[n].valid) for n in ("A", "B", "P")}
    chose = np.asarray(emitted["P"].transition.action)  # step t + 1 holds tick t's choice
    # *P is ticked every tick; its children only when chosen (each child succeeds at once, so
    # every option is one tick long under either credit)
    assert valid["P"][1:].all()
    np.testing.assert_array_equal(valid["A"][1:], chose[1:] == 0)
    np.testing.assert_array_equal(valid["B"][1:], chose[1:] == 1)
    np.testing.assert_allclose(np.asarray(emitted["P"].transition.reward)[1:],
                               PARENT_SCALE * np.where(chose[1:] == PARENT_RIGHT, 1.0, -1.0))
    for name in ("A", "B"):
        v = valid[name]
        action = np.asarray(emitted[name].transition.action)[v]
        reward = np.asarray(emitted[name].transition.reward)[v]
        assert v.sum() > 20 and set(np.unique(action)) == {0, 1}
        np.testing.assert_allclose(reward, reward_of(name)(None, {name.lower(): action}, None))


@pytest.mark.parametrize("credit", ["tick", "option"])
def test_nested_nodes_learn_their_answers_together(credit):
    result = train_tree(_setup(credit), jax.random.key(2), progress=False)
    trainer = result.trainer
    greedy = trainer.greedy_params(result.params)
    obs, _ = trainer.setup.env.reset(jax.random.key(3))
    tree = trainer.tree
    for zone in (False, True):
        o = dict(obs, zone=jnp.asarray(zone))
        out = tree.tick(greedy, tree.init(), o, jax.random.key(4))
        assert int(out.trace.learning["P"].action) == PARENT_RIGHT
        assert int(out.command["b"]) == RIGHT["B"]
        # *A is not ticked under the greedy parent: ask its policy directly
        lt = out.trace.learning["A"]
        a, _ = tree.policies["A"](greedy["A"], lt.obs, lt.mask, jax.random.key(5))
        assert int(a) == RIGHT["A"]

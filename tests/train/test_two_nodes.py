"""Two learning nodes in one rollout each get exactly their own transitions: a probe world echoes
each node's command field into the next observation, *A is rewarded (+-1) for choosing action 0
and *B (+-10) for action 1, both trained together in one tree."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbt import SUCCESS, Action, Condition, Fallback, LearningAction, Parallel, Sequence, act
from train.algos.dqn import DQNConfig
from train.envs.worlds import FunctionalWorlds
from train.nodes.learners import NodeLearner
from train.nodes.trainer import TreeConfig, TreeLearningSetup, make_tree_trainer, train_tree

LENGTH = 8
UNSET = -1  # a command field no node wrote this tick
DQN = DQNConfig(widths=(16,), learning_rate=3e-3, batch_size=64, gradient_steps=4,
                learning_starts=128, target_update_interval=256, exploration_fraction=0.3)
CONFIG = TreeConfig(num_worlds=16, rollout_steps=8, total_steps=16 * 8 * 20,
                    updates_per_call=10, pool_size=16)
SCALE = {"A": 1.0, "B": 10.0}
RIGHT = {"A": 0, "B": 1}


def _obs(key, t, a, b):
    return {"zone": jax.random.bernoulli(key), "t": t, "a": a, "b": b}


def echo_world() -> FunctionalWorlds:
    """`obs["a"]`, `obs["b"]`: the command fields of the tick before (UNSET when not written);
    `obs["zone"]`: a random bit each tick."""
    unset = jnp.asarray(UNSET, jnp.int32)

    def reset(key):
        k, nxt = jax.random.split(key)
        obs = _obs(k, jnp.zeros((), jnp.int32), unset, unset)
        return obs, (nxt, obs["t"])

    def step(key, state, command):
        del key
        k, t = state
        k_obs, nxt = jax.random.split(k)
        obs = _obs(k_obs, t + 1, jnp.asarray(command["a"], jnp.int32),
                   jnp.asarray(command["b"], jnp.int32))
        return obs, (nxt, t + 1), jnp.asarray(False), t + 1 >= LENGTH

    return FunctionalWorlds(reset, step, {"a": unset, "b": unset}, time_limit=LENGTH)


def reward_of(name: str):
    """+-SCALE[name] for the node's own field set to RIGHT[name] or not; 0 when unset."""
    field = name.lower()

    def reward(obs, next_obs, node):
        del obs, node
        v = next_obs[field]
        return SCALE[name] * jnp.where(v == UNSET, 0.0, jnp.where(v == RIGHT[name], 1.0, -1.0))
    return reward


def node(name: str) -> LearningAction:
    field = name.lower()
    actions = tuple(Action(f"{field}{i}", lambda obs, bb, i=i: act(SUCCESS, **{field: i}))
                    for i in (0, 1))
    return LearningAction(name, actions, (Condition("zone?", lambda obs, bb: obs["zone"]),))


TREES = {
    "parallel": lambda: Parallel([node("A"), node("B")]),  # both ticked every tick
    "fallback": lambda: Fallback([Sequence([Condition("zone?", lambda o, bb: o["zone"]),
                                            node("A")]), node("B")]),  # one of them a tick
}


def _setup(tree: str) -> TreeLearningSetup:
    return TreeLearningSetup(TREES[tree](), echo_world(),
                             {n: NodeLearner(DQN, reward_of(n)) for n in ("A", "B")}, CONFIG)


@pytest.mark.parametrize("tree", sorted(TREES))
def test_each_node_gets_only_its_own_transitions(tree):
    trainer = make_tree_trainer(_setup(tree))
    state = jax.jit(trainer.init)(jax.random.key(0))
    params = trainer.act_params(state.params, {"A": 1.0, "B": 1.0})  # random actions
    _, (emitted, _) = jax.jit(trainer.rollout.run)(params, state.carry, state.pool,
                                                   jax.random.key(1))
    valid = {n: np.asarray(emitted[n].valid) for n in ("A", "B")}
    for name in ("A", "B"):
        tr = emitted[name].transition
        v = valid[name]
        action, reward = np.asarray(tr.action)[v], np.asarray(tr.reward)[v]
        assert v.sum() > 20 and set(np.unique(action)) == {0, 1}
        # the rewards are its own (scale) and follow its own action
        expected = SCALE[name] * np.where(action == RIGHT[name], 1.0, -1.0)
        np.testing.assert_allclose(reward, expected)
    # a tick's transition is emitted at the next tick: one per node a tick (parallel), one per
    # tick between them (fallback)
    ticks = valid["A"][1:].size
    if tree == "parallel":
        assert valid["A"][1:].all() and valid["B"][1:].all()
    else:
        assert valid["A"][1:].sum() + valid["B"][1:].sum() == ticks


@pytest.mark.parametrize("tree", sorted(TREES))
def test_both_learn_their_own_answer(tree):
    result = train_tree(_setup(tree), jax.random.key(2), progress=False)
    trainer = result.trainer
    greedy = trainer.greedy_params(result.params)
    obs, _ = trainer.setup.env.reset(jax.random.key(3))
    for zone in (False, True):
        o = dict(obs, zone=jnp.asarray(zone))
        out = trainer.tree.tick(greedy, trainer.tree.init(), o, jax.random.key(4))
        if tree == "parallel" or zone:
            assert int(out.command["a"]) == RIGHT["A"]
        if tree == "parallel" or not zone:
            assert int(out.command["b"]) == RIGHT["B"]

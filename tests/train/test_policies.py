"""train.policies: sub-tree copies per type, policy export/import across trees (wrong spaces
refused), retraining one node with the others bit-identical, and per-type routing."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _fight_obs import batch_obs, fake_fight_world

import sims
from jaxbt import compile as compile_tree
from jaxbt.learning import observation_space
from jaxbt.nodes import LearningControl
from train.nodes import policies as pol
from train.nodes.learners import NodeLearner
from train.nodes.trainer import TreeConfig, TreeLearningSetup, make_tree_trainer
from train.thesis import exp1 as ex
from train.thesis import exp2, exp3
from train.thesis.budgets import budget_of
from train.thesis.leaves import ENEMY_TYPES
from train.thesis.rewards import fight_reward

WORLD = fake_fight_world()
DQN = ex.dqn_algorithm(budget_of("tiny")).replace(widths=(16,), learning_starts=16,
                                                     batch_size=32)
CONFIG = TreeConfig(num_worlds=8, rollout_steps=4, total_steps=8 * 4 * 4, updates_per_call=4,
                    pool_size=8)


def _setup(tree, names):
    return TreeLearningSetup(tree, WORLD, {n: NodeLearner(DQN, fight_reward) for n in names},
                             CONFIG, mission_reward=fight_reward)


@pytest.fixture(scope="module")
def trainers():
    """Trainers of Figure 24 (one Control), Figure 30 (two copies) and the Observation tree."""
    return {
        "one": make_tree_trainer(_setup(exp2.control_tree(turn=True), [exp2.CONTROL_NODE])),
        "two": make_tree_trainer(_setup(exp3.type_tree(2), exp3.type_node_names(2))),
        "obs": make_tree_trainer(_setup(exp2.control_tree(turn=True, observe_type=True),
                                        [exp2.CONTROL_NODE])),
    }


def test_copy_subtree_renames_learning_node_and_copies_every_node():
    template = exp2.control_node(turn=True)
    copy = pol.copy_subtree(template, {"Control": "Control creeper"})
    assert isinstance(copy, LearningControl) and copy.name == "Control creeper"
    assert template.name == "Control"  # the original is untouched
    old, new = pol.learning_nodes(template), pol.learning_nodes(copy)
    assert len(old) == len(new) == 1
    assert len(copy.children) == len(template.children) == 12
    assert all(a is not b for a, b in zip(copy.children, template.children, strict=True))
    assert [c.name for c in copy.children] == [c.name for c in template.children]
    assert observation_space(copy) == observation_space(template)
    with pytest.raises(pol.PolicyError, match=r"no learning node named \['Fight'\]"):
        pol.copy_subtree(template, {"Fight": "x"})


def test_type_copies_have_independent_policies(trainers):
    """Each copy has its own parameters: changing one changes only that node's choices."""
    tr = trainers["two"]
    names = exp3.type_node_names(2)
    params = tr.init_params(jax.random.key(0))
    assert set(params) == set(names)
    leaves = [jax.tree.leaves(params[n]) for n in names]
    assert any(not np.array_equal(a, b) for a, b in zip(*leaves, strict=True))
    obs = batch_obs(jax.random.key(1), 256)
    tick = jax.jit(jax.vmap(tr.tree.tick, in_axes=(None, 0, 0, 0)))
    state = jax.vmap(lambda _: tr.tree.init())(jnp.arange(256))
    keys = jax.random.split(jax.random.key(2), 256)

    def actions(p):
        out = tick(tr.greedy_params(p), state, obs, keys)
        return {n: (np.asarray(out.trace.learning[n].ticked),
                    np.asarray(out.trace.learning[n].action)) for n in names}

    base = actions(params)
    creeper, other = names
    changed = dict(params)
    changed[creeper] = tr.init_params(jax.random.key(9))[creeper]
    after = actions(changed)
    t_o, a_o = base[other]
    np.testing.assert_array_equal(after[other][1][t_o], a_o[t_o])  # the other copy: same
    t_c, a_c = base[creeper]
    assert t_c.any() and (after[creeper][1][t_c] != a_c[t_c]).any()


@pytest.mark.parametrize("n_types", [2, 3])
def test_creeper_branch_is_ticked_exactly_when_the_enemy_is_a_creeper(n_types):
    tree = compile_tree(exp3.type_tree(n_types), obs=jax.tree.map(lambda x: x[0],
                                                                batch_obs(jax.random.key(0), 1)),
                        command=sims.commands.noop())
    obs = batch_obs(jax.random.key(3), 512)
    out = jax.vmap(tree.tick, in_axes=(None, 0, 0, 0))(
        None, jax.vmap(lambda _: tree.init())(jnp.arange(512)), obs,
        jax.random.split(jax.random.key(4), 512))
    close, kind = np.asarray(obs["enemy_close"]), np.asarray(obs["enemy_type"])
    for t, enemy in enumerate(ENEMY_TYPES):
        ticked = np.asarray(out.trace.learning[exp3.node_for_type(n_types, enemy)].ticked)
        mine = close & np.isin(kind, [ENEMY_TYPES.index(e) for e in
                                      next(g for g in exp3.TYPE_GROUPS[n_types] if enemy in g)])
        np.testing.assert_array_equal(ticked, mine)
        assert (close & (kind == t)).any()


def test_export_import_across_trees(trainers, tmp_path):
    one, two = trainers["one"], trainers["two"]
    params = one.init_params(jax.random.key(5))[exp2.CONTROL_NODE]
    path = pol.export_policy(tmp_path / "control.jbt", one, exp2.CONTROL_NODE, params,
                             configuration="No type info")
    creeper = exp3.node_for_type(2, "creeper")
    loaded = pol.import_policy(path, two, creeper)
    for a, b in zip(jax.tree.leaves(loaded), jax.tree.leaves(params), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_import_refuses_a_wrong_observation_space(trainers, tmp_path):
    one, obs_tree = trainers["one"], trainers["obs"]
    params = one.init_params(jax.random.key(5))[exp2.CONTROL_NODE]
    path = pol.export_policy(tmp_path / "control.jbt", one, exp2.CONTROL_NODE, params)
    with pytest.raises(pol.PolicyError,
                       match=r"does not fit node 'Control': observation space "
                             r"Box\(shape=\(12,\)\) in the file, node 'Control' has "
                             r"Box\(shape=\(15,\)\)"):
        pol.import_policy(path, obs_tree, exp2.CONTROL_NODE)
    with pytest.raises(pol.PolicyError, match="no trained learning node 'Fight'"):
        pol.import_policy(path, one, "Fight")


def test_import_refuses_a_wrong_action_space(trainers, tmp_path):
    """Experiment 1's 9-action Fight policy cannot drive the 12-child Control node."""
    fight = make_tree_trainer(TreeLearningSetup(
        ex.configuration("DQN 5 obs").tree(), WORLD,
        {"Fight": NodeLearner(DQN, fight_reward)}, CONFIG))
    path = pol.export_policy(tmp_path / "fight.jbt", fight, "Fight",
                             fight.init_params(jax.random.key(0))["Fight"])
    with pytest.raises(pol.PolicyError, match=r"saved from node 'Fight'.*action space "
                                              r"Discrete\(9\) in the file.*Discrete\(12\)"):
        pol.import_policy(path, trainers["one"], exp2.CONTROL_NODE)


def test_retrain_one_node_leaves_the_others_bit_identical(trainers):
    names = exp3.type_node_names(2)
    creeper, other = names
    start = trainers["two"].init_params(jax.random.key(7))
    setup = _setup(exp3.type_tree(2), names)
    result = pol.retrain_node(setup, creeper, start, jax.random.key(8), progress=False)
    for a, b in zip(jax.tree.leaves(result.params[other]), jax.tree.leaves(start[other]),
                    strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    moved = [not np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(
        jax.tree.leaves(result.params[creeper]), jax.tree.leaves(start[creeper]), strict=True)]
    assert any(moved)
    assert result.trainer.learners[other].learner.frozen
    assert not result.trainer.learners[creeper].learner.frozen
    with pytest.raises(pol.PolicyError, match="cannot train 'Control zombie'"):
        pol.frozen_learners(setup, start, "Control zombie")
    with pytest.raises(pol.PolicyError, match="cannot freeze 'Control skeleton zombie'"):
        pol.frozen_learners(setup, {}, creeper)

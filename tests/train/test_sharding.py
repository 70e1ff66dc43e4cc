"""The layout `train.io.distributed` gives a training state (worlds split, the rest
replicated), read from abstract states so nothing compiles, and its clear refusals; the
runs themselves are compared across devices and processes in test_devices.py."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from jax.sharding import Mesh, PartitionSpec

from train.algos import dqn
from train.algos.trainer import make_train
from train.envs.gymnax import make_gymnax
from train.io import distributed
from train.nodes import probes as tp
from train.nodes.learners import NodeLearner
from train.nodes.trainer import TreeConfig, TreeLearningSetup, make_tree_trainer


def _flat(num_envs: int = 4):
    env, params = make_gymnax("CartPole-v1")
    config = dqn.DQNConfig(widths=(8,), num_envs=num_envs, learning_starts=8, buffer_size=64,
                           total_timesteps=num_envs * 8, updates_per_call=1)
    return make_train(config, env, params)


def _tree(num_worlds: int = 4):
    setup = TreeLearningSetup(
        tp.side_tree("S"), tp.side_world(4),
        {"S": NodeLearner(dqn.DQNConfig(widths=(8,), buffer_size=64), tp.hit_reward)},
        TreeConfig(num_worlds=num_worlds, rollout_steps=2, total_steps=num_worlds * 2,
                   updates_per_call=1, pool_size=4))
    return make_tree_trainer(setup)


def _specs(tree) -> list[PartitionSpec]:
    return [s.spec for s in jax.tree.leaves(tree)]


def _mesh() -> Mesh:
    return distributed.world_mesh(1)


@pytest.mark.parametrize("make,world", [(_flat, "env"), (_tree, "carry")])
def test_world_leaves_are_split_and_the_rest_replicated(make, world):
    trainer = make()
    abstract = jax.eval_shape(trainer.init, jax.random.key(0))
    shardings = distributed.state_shardings(abstract, _mesh())
    assert type(abstract).world_fields == (world,)
    split = _specs(getattr(shardings, world))
    assert split and all(s == PartitionSpec(distributed.WORLD_AXIS) for s in split)
    # every leaf of the world part leads with the world batch, as the split assumes
    n = trainer.config.num_envs if world == "env" else trainer.config.num_worlds
    assert all(leaf.shape[0] == n for leaf in jax.tree.leaves(getattr(abstract, world)))
    rest = [f for f in ("learner", "nodes", "pool", "key", "update_step", "env_steps")
            if hasattr(abstract, f)]
    for name in rest:  # parameters, optimiser, replay buffers, pool, counters: replicated
        assert all(s == PartitionSpec() for s in _specs(getattr(shardings, name))), name


def test_a_seed_axis_in_front_moves_the_split_to_the_next_axis():
    trainer = _tree()
    abstract = jax.eval_shape(jax.vmap(trainer.init),
                              jax.numpy.stack([jax.random.key(0), jax.random.key(1)]))
    shardings = distributed.state_shardings(abstract, _mesh(), axis=1)
    assert set(_specs(shardings.carry)) == {PartitionSpec(None, distributed.WORLD_AXIS)}
    assert set(_specs(shardings.nodes)) == {PartitionSpec()}


def test_worlds_that_do_not_split_evenly_are_refused():
    abstract = jax.eval_shape(_tree(3).init, jax.random.key(0))
    devices = np.asarray([jax.devices()[0]] * 2)  # a 2-slot mesh, only its shape is read
    with pytest.raises(ValueError, match="multiple of 2"):
        distributed.state_shardings(abstract, Mesh(devices, (distributed.WORLD_AXIS,)))


def test_a_state_without_world_fields_is_refused():
    with pytest.raises(TypeError, match="world_fields"):
        distributed.state_shardings({"params": jax.ShapeDtypeStruct((2,), np.float32)},
                                    _mesh())


def test_mesh_requests_beyond_the_machine_are_refused():
    n = len(jax.devices())
    with pytest.raises(ValueError, match=rf"devices={n + 1}: this run has {n}"):
        distributed.world_mesh(n + 1)
    with pytest.raises(ValueError, match="devices=0"):
        distributed.world_mesh(0)
    with pytest.raises(TypeError, match="devices must be"):
        distributed.world_mesh("two")
    with pytest.raises(ValueError, match="one axis"):
        distributed.world_mesh(Mesh(np.asarray(jax.devices()[:1]), ("other",)))
    assert distributed.world_mesh(1).shape == {distributed.WORLD_AXIS: 1}


def test_training_mesh_holds_only_inside_its_block():
    assert distributed.current_mesh() is None
    with distributed.training_mesh(1) as mesh:
        assert distributed.current_mesh() is mesh
        assert mesh.shape == {distributed.WORLD_AXIS: 1}
    assert distributed.current_mesh() is None


@pytest.mark.parametrize("args,match", [
    ((2, 2, "127.0.0.1:1234"), "process_id must be in"),
    ((0, 0, "127.0.0.1:1234"), "num_processes must be >= 1"),
    ((2, 0, "127.0.0.1"), "HOST:PORT"),
    ((2, 0, "127.0.0.1:99999"), "port must be <= 65535"),
    ((2, True, "127.0.0.1:1234"), "process_id must be an int"),
])
def test_bad_process_settings_are_refused_before_anything_starts(args, match):
    with pytest.raises((ValueError, TypeError), match=match):
        distributed.initialize(*args)
    assert jax.process_count() == 1


@pytest.mark.parametrize("extra", [["--processes", "2"],
                                   ["--process-id", "0", "--coordinator", "127.0.0.1:1"]])
def test_the_command_refuses_half_a_process_setting(extra, capsys):
    from train.cli import main

    assert main(["train", "DQN 5 obs", *extra]) == 2
    assert "--processes, --process-id and --coordinator go together" in capsys.readouterr().err
    assert jax.process_count() == 1

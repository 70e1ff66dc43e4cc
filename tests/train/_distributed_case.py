"""Tiny training runs for the device and process tests, run as a script in a fresh interpreter
(the device count and `jax.distributed` must be fixed before JAX starts):

    python _distributed_case.py OUT MODE [PROCESSES PROCESS_ID COORDINATOR CHECKPOINTS]

MODE `ref`: one device. `devices`: the ref runs and the same runs on a 2-device mesh (needs
XLA_FLAGS=--xla_force_host_platform_device_count=2). `processes`: this process's part of a
multi-process run (all its devices), half the updates then a resume from the checkpoint;
afterwards process 1 exits and process 0 starts another run, which must fail at once. Process
0 (or the only process) writes OUT.npz with every case's learned parameters and env steps.
"""

from __future__ import annotations

import os
import sys

import numpy as np

CASES_ENV = "JAXBT_DEVICE_CASES"
"""Comma-separated names of the cases to run (the test module sets it)."""


def cases():
    """(name, trainer factory): a tree with a DQN node on the side world (a tree-training row
    in miniature), and PPO and DQN on gymnax CartPole, each a few updates of 4 worlds."""
    from train.algos import dqn, ppo
    from train.algos.trainer import make_train
    from train.envs.gymnax import make_gymnax
    from train.nodes import probes as tp
    from train.nodes.learners import NodeLearner
    from train.nodes.trainer import TreeConfig, TreeLearningSetup, make_tree_trainer

    env, params = make_gymnax("CartPole-v1")
    tree = TreeLearningSetup(
        tp.side_tree("S"), tp.side_world(8),
        {"S": NodeLearner(dqn.DQNConfig(widths=(16,), batch_size=16, learning_starts=16,
                                        target_update_interval=32), tp.hit_reward)},
        TreeConfig(num_worlds=4, rollout_steps=8, total_steps=4 * 8 * 4, updates_per_call=2,
                   pool_size=8))
    flat_ppo = ppo.PPOConfig(widths=(16,), num_envs=4, n_steps=16, num_minibatches=2,
                             update_epochs=2, total_timesteps=4 * 16 * 4, updates_per_call=2)
    flat_dqn = dqn.DQNConfig(widths=(16,), num_envs=4, learning_starts=32, buffer_size=256,
                             batch_size=16, target_update_interval=32, total_timesteps=4 * 40,
                             updates_per_call=20)
    return {"tree": lambda: make_tree_trainer(tree),
            "ppo": lambda: make_train(flat_ppo, env, params),
            "dqn": lambda: make_train(flat_dqn, env, params)}


def flat(state) -> dict[str, np.ndarray]:
    import jax

    out = {jax.tree_util.keystr(p): np.asarray(x)
           for p, x in jax.tree_util.tree_flatten_with_path(state.params)[0]}
    out["env_steps"] = np.asarray(state.env_steps)
    return out


def main(out: str, mode: str, *dist: str) -> None:
    if mode == "processes":
        from train.io import distributed

        distributed.initialize(int(dist[0]), int(dist[1]), dist[2], heartbeat_timeout_s=5,
                               init_timeout_s=60)
    import jax

    from train.io import distributed
    from train.io.run import run_training

    key = jax.random.key(3)
    results: dict[str, np.ndarray] = {}
    wanted = os.environ.get(CASES_ENV, "").split(",")
    for name, make in cases().items():
        if name not in wanted:
            continue
        trainer = make()
        if mode in ("ref", "devices"):
            if mode == "devices":
                assert jax.device_count() == 2, jax.devices()
            state, _ = run_training(trainer, key, progress=False)
            results.update({f"ref/{name}/{k}": v for k, v in flat(state).items()})
        if mode == "devices":  # the same run, driven chunk by chunk on a 2-device mesh
            runner = distributed.MeshTrainer(trainer, distributed.world_mesh(2))
            state = runner.init(key)
            results.update({f"init/{name}/{k}": v for k, v in flat(runner.gather(state)).items()})
            leaf = jax.tree.leaves(getattr(state, type(state).world_fields[0]))[0]
            results[f"split/{name}"] = np.asarray(
                [len(leaf.sharding.device_set), leaf.addressable_shards[0].data.shape[0]])
            for _ in range(trainer.num_updates // trainer.config.updates_per_call):
                state, _ = runner.update(state)
            results.update({f"2dev/{name}/{k}": v for k, v in flat(runner.gather(state)).items()})
        if mode == "processes":
            ckpt = f"{dist[3]}/{name}"  # a folder every process reads
            trainer = distributed.MeshTrainer(trainer, distributed.world_mesh())  # both runs
            half = trainer.num_updates // 2 // trainer.config.updates_per_call
            half *= trainer.config.updates_per_call
            run_training(trainer, key, half, checkpoint_dir=ckpt, progress=False)
            state, _ = run_training(trainer, key, checkpoint_dir=ckpt, resume=True,
                                    progress=False)
            results[f"resumed/{name}"] = np.asarray(half)
            results.update({f"2proc/{name}/{k}": v for k, v in flat(state).items()})
    if jax.process_index() == 0:
        np.savez(out, **results)
    if mode == "processes":  # then process 1 leaves, and process 0 must stop, not hang
        if jax.process_index() == 1:
            os._exit(3)
        run_training(trainer, key, progress=False)


if __name__ == "__main__":
    main(*sys.argv[1:])

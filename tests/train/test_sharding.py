"""Sharded training on 2 forced CPU devices matches one device (run in a subprocess, since the
device count must be fixed before jax is imported)."""

import json
import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import json
    import jax
    import numpy as np
    from train import sharding
    from train.algos import dqn
    from train.algos import ppo
    from train.envs.gymnax import make_gymnax

    assert len(jax.devices()) == 2, jax.devices()
    env, params = make_gymnax("CartPole-v1")
    mesh = sharding.env_mesh()
    out = {}
    configs = {
        "ppo": (ppo, ppo.PPOConfig(num_envs=4, n_steps=16, num_minibatches=2, update_epochs=2,
                                   total_timesteps=4 * 16 * 4, updates_per_call=2)),
        "dqn": (dqn, dqn.DQNConfig(num_envs=4, learning_starts=32, buffer_size=256,
                                   total_timesteps=4 * 40, updates_per_call=20)),
    }
    for name, (module, config) in configs.items():
        trainer = module.make_train(config, env, params)
        key = jax.random.key(3)
        ref, ref_m = jax.jit(trainer.train)(key)
        state = sharding.sharded_init(trainer, mesh)(key)
        update = sharding.sharded_update(trainer, mesh)
        for _ in range(trainer.num_updates // config.updates_per_call):
            state, m = update(state)
        leaf = jax.tree.leaves(state.env.obs)[0]
        diffs = jax.tree.map(lambda a, b: float(np.max(np.abs(np.asarray(a) - np.asarray(b)))),
                             state.params, ref.params)
        out[name] = {
            "n_shards": len(leaf.sharding.device_set),
            "shard_shape": list(leaf.addressable_shards[0].data.shape),
            "max_param_diff": max(jax.tree.leaves(diffs)),
            "param_scale": max(float(np.max(np.abs(np.asarray(x)))) for x in
                               jax.tree.leaves(ref.params)),
            "obs_diff": float(np.max(np.abs(np.asarray(state.env.obs) - np.asarray(ref.env.obs)))),
            "env_steps": [int(state.env_steps), int(ref.env_steps)],
        }
    print(json.dumps(out))
    """
)


def test_two_device_sharding_matches_one_device():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2")
    env["JAX_PLATFORMS"] = "cpu"
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for name, r in result.items():
        assert r["n_shards"] == 2, (name, r)
        assert r["shard_shape"][0] == 2, (name, r)  # 4 envs split 2 + 2
        assert r["env_steps"][0] == r["env_steps"][1], (name, r)
        assert r["max_param_diff"] < 1e-4 * max(r["param_scale"], 1.0), (name, r)
        assert r["obs_diff"] < 1e-3, (name, r)

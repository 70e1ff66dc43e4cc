"""Training numbers change only on purpose: a few training chunks of Experiment 1's DQN 5 obs and
PPO 5 obs rows and of DQN and PPO on CartPole, on fixed keys, against recorded metrics
(tests/train/data/redesign_behaviour.json). The tree rows are as recorded at the commit before
the train/ redesign; the flat CartPole rows were re-recorded when EnvBatch began drawing a
rollout's resets before the rollout (`EnvBatch.draw_resets`), which changed their random stream,
and again, unchanged in value, when they were cut to the prefix that agrees across CPUs.

    python tests/train/test_redesign_behaviour.py --record [LABEL ...]   # rewrite the fixture
"""

import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train import make_gymnax, make_train
from train.algos.dqn import DQNConfig
from train.algos.ppo import PPOConfig
from train.nodes.trainer import make_tree_trainer
from train.thesis import exp1 as ex
from train.thesis.budgets import replace_budget

FIXTURE = Path(__file__).parent / "data" / "redesign_behaviour.json"
RECORDED = json.loads(FIXTURE.read_text())
TREE_ROWS = ("DQN 5 obs", "PPO 5 obs")
FLAT_ROWS = ("dqn_cartpole", "ppo_cartpole")


def _flat(metrics):
    return {"/".join(str(getattr(k, "key", k)) for k in path): np.asarray(v)
            for path, v in jax.tree_util.tree_flatten_with_path(metrics)[0]}


def _param_sums(params):
    return [float(jnp.sum(jnp.asarray(x, jnp.float32))) for x in jax.tree.leaves(params)]


def _run_tree_row(name):
    budget = replace_budget("tiny", total_steps=16 * 4 * 4 * 3)
    trainer = make_tree_trainer(ex.learning_setup(ex.configuration(name), budget))
    state = trainer.init(jax.random.key(7))
    update = jax.jit(trainer.update)
    rows = []
    for _ in range(3):
        state, metrics = update(state)
        rows.append(_flat(metrics))
    return rows, _param_sums(state.params["Fight"]), int(state.env_steps)


def _run_flat_row(label):
    env, env_params = make_gymnax("CartPole-v1")
    # The first 60 DQN / 6 PPO updates of longer schedules. CartPole's trajectories part where
    # float rounding flips one action: on another CPU that came at DQN's 100th update and PPO's
    # 9th; these prefixes agreed there within a tenth of the tolerance below.
    config = (DQNConfig.cartpole(total_timesteps=32 * 100 * 3, updates_per_call=20,
                                 learning_starts=500) if label == "dqn_cartpole"
              else PPOConfig.cartpole(total_timesteps=32 * 64 * 30, updates_per_call=2))
    trainer = make_train(config, env, env_params)
    state = trainer.init(jax.random.key(3))
    update = jax.jit(trainer.update)
    rows = []
    for _ in range(3):
        state, metrics = update(state)
        rows.append({k: np.asarray(v) for k, v in metrics.items()})
    return rows, _param_sums(state.params), int(state.env_steps)


def _run(label):
    return _run_tree_row(label) if label in TREE_ROWS else _run_flat_row(label)


def _compare(label, rows, params, env_steps):
    old = RECORDED[label]
    assert env_steps == old["env_steps"]
    for got, want in zip(rows, old["metrics"], strict=True):
        for name, value in want.items():  # every recorded metric, same name, same value
            np.testing.assert_allclose(np.asarray(got[name], np.float64),
                                       np.asarray(value, np.float64), rtol=1e-5, atol=1e-6,
                                       err_msg=f"{label}: {name}")
    np.testing.assert_allclose(params, old["params"], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", TREE_ROWS)
def test_exp1_rows_train_as_before(name):
    _compare(name, *_run_tree_row(name))


@pytest.mark.parametrize("label", FLAT_ROWS)
def test_flat_trainers_train_as_before(label):
    _compare(label, *_run_flat_row(label))


def record(labels=TREE_ROWS + FLAT_ROWS) -> None:
    """Rewrite the fixture's rows for `labels` from the runs the tests make, keeping each row's
    recorded metric names (so a re-recording changes values, never what is checked)."""
    recorded = json.loads(FIXTURE.read_text())
    for label in labels:
        rows, params, env_steps = _run(label)
        names = [list(row) for row in recorded[label]["metrics"]]
        recorded[label] = {
            "metrics": [{n: np.asarray(row[n]).tolist() for n in keep}
                        for row, keep in zip(rows, names, strict=True)],
            "params": params, "env_steps": env_steps,
        }
    FIXTURE.write_text(json.dumps(recorded))


if __name__ == "__main__":
    if sys.argv[1:2] != ["--record"]:
        sys.exit(__doc__)
    record(tuple(sys.argv[2:]) or TREE_ROWS + FLAT_ROWS)

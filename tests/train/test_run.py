"""The host loop: exact resume, metric files, refusals on resume, and the NaN/inf guard."""

from __future__ import annotations

import dataclasses
import shutil
import struct as pystruct

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from train.algos.ppo import PPOConfig, make_train
from train.envs.gymnax import make_gymnax
from train.io import checkpoint as ck
from train.io.metrics import NonFiniteError, read_csv
from train.io.run import checkpoint_path, run_training

TINY = PPOConfig.cartpole(
    num_envs=2,
    n_steps=16,
    num_minibatches=2,
    update_epochs=2,
    widths=(8, 8),
    total_timesteps=2 * 16 * 8,
    updates_per_call=2,
)  # 8 updates in chunks of 2


@pytest.fixture(scope="module")
def cartpole_trainer():
    env, params = make_gymnax("CartPole-v1")
    return make_train(TINY, env, params)


@pytest.fixture(scope="module")
def uninterrupted(cartpole_trainer):
    return run_training(cartpole_trainer, jax.random.key(0), 8, progress=False)


def leaves_equal(a, b) -> bool:
    def raw(x):
        x = jax.random.key_data(x) if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key) else x
        return np.asarray(x)

    la, ta = jax.tree.flatten(a)
    lb, tb = jax.tree.flatten(b)
    return ta == tb and all(np.array_equal(raw(x), raw(y)) for x, y in zip(la, lb, strict=True))


def test_resume_continues_bit_identically(tmp_path, cartpole_trainer, uninterrupted):
    key = jax.random.key(0)
    run_training(cartpole_trainer, key, 4, checkpoint_dir=tmp_path, progress=False)
    assert ck.read_checkpoint_info(checkpoint_path(tmp_path))["step"] == 4
    resumed, history = run_training(
        cartpole_trainer, key, 8, checkpoint_dir=tmp_path, progress=False, resume=True
    )
    full_state, full_history = uninterrupted
    assert leaves_equal(resumed, full_state)  # params, optimiser, envs, key, counters
    np.testing.assert_array_equal(history["update"], np.arange(5, 9))
    for name, column in history.items():
        np.testing.assert_array_equal(column, full_history[name][4:], err_msg=name)


def test_dqn_resume_restores_the_replay_buffer_exactly(tmp_path):
    from train.algos.dqn import DQNConfig
    from train.algos.dqn import make_train as make_dqn

    env, params = make_gymnax("CartPole-v1")
    config = DQNConfig.cartpole(
        total_timesteps=2 * 40 * 6,
        num_envs=2,
        buffer_size=300,
        learning_starts=64,
        batch_size=16,
        widths=(8,),
        target_update_interval=50,
        updates_per_call=40,
    )  # 6 chunks of 40 updates; the buffer wraps around before the checkpoint
    trainer = make_dqn(config, env, params)
    key = jax.random.key(3)
    run_training(trainer, key, 120, checkpoint_dir=tmp_path, progress=False)
    resumed, _ = run_training(
        trainer, key, 240, checkpoint_dir=tmp_path, progress=False, resume=True
    )
    whole, _ = run_training(trainer, key, 240, progress=False)
    assert leaves_equal(resumed, whole)


def test_chunked_loop_matches_the_whole_run_in_one_jit(cartpole_trainer, uninterrupted):
    whole_state, whole_metrics = jax.jit(cartpole_trainer.train)(jax.random.key(0))
    assert leaves_equal(uninterrupted[0].params, whole_state.params)
    np.testing.assert_array_equal(
        uninterrupted[1]["ppo/value_loss"], np.asarray(whole_metrics["value_loss"], np.float64)
    )


def test_crash_between_checkpoints_leaves_no_duplicate_csv_rows(
    tmp_path, cartpole_trainer, uninterrupted
):
    key = jax.random.key(0)
    run_training(
        cartpole_trainer, key, 4, checkpoint_dir=tmp_path, log_dir=tmp_path, progress=False
    )
    saved = tmp_path / "at4.jbt"
    shutil.copy(checkpoint_path(tmp_path), saved)
    # The run goes on to update 6, logging it, then "crashes" back to the checkpoint of update 4.
    run_training(
        cartpole_trainer,
        key,
        6,
        checkpoint_dir=tmp_path,
        log_dir=tmp_path,
        progress=False,
        resume=True,
    )
    shutil.copy(saved, checkpoint_path(tmp_path))
    run_training(
        cartpole_trainer,
        key,
        8,
        checkpoint_dir=tmp_path,
        log_dir=tmp_path,
        progress=False,
        resume=True,
    )
    csv = read_csv(tmp_path / "metrics.csv")
    np.testing.assert_array_equal(csv["update"], np.arange(1, 9))
    full = uninterrupted[1]
    np.testing.assert_array_equal(csv["env_steps"], full["env_steps"])
    np.testing.assert_allclose(csv["ppo/value_loss"], full["ppo/value_loss"], rtol=1e-12)
    np.testing.assert_allclose(csv["ppo/episode_return"], full["ppo/episode_return"], rtol=1e-12)


def read_tensorboard_scalars(log_dir) -> dict[str, dict[int, float]]:
    """Scalars of every event file in `log_dir`, parsed from the TFRecord framing."""
    from tensorboardX.proto import event_pb2

    scalars: dict[str, dict[int, float]] = {}
    for path in sorted(log_dir.glob("events.out.tfevents.*")):
        blob, offset = path.read_bytes(), 0
        while offset < len(blob):
            (length,) = pystruct.unpack_from("<Q", blob, offset)
            data = blob[offset + 12 : offset + 12 + length]
            offset += 12 + length + 4
            event = event_pb2.Event.FromString(data)
            for value in event.summary.value:
                scalars.setdefault(value.tag, {})[event.step] = value.simple_value
    return scalars


def test_tensorboard_and_csv_hold_every_update(tmp_path, cartpole_trainer):
    _, history = run_training(
        cartpole_trainer, jax.random.key(0), 4, log_dir=tmp_path, progress=False
    )
    scalars = read_tensorboard_scalars(tmp_path)
    steps = history["env_steps"].astype(int)
    assert sorted(scalars["ppo/value_loss"]) == list(steps)
    np.testing.assert_allclose(
        [scalars["ppo/value_loss"][s] for s in steps], history["ppo/value_loss"], rtol=1e-6
    )
    csv = read_csv(tmp_path / "metrics.csv")
    assert set(csv) == set(history)
    # Updates in which no episode ended have no return (blank in CSV, absent from TensorBoard).
    no_episode = history["ppo/episodes"] == 0
    assert np.isnan(history["ppo/episode_return"][no_episode]).all()
    assert len(scalars.get("ppo/episode_return", {})) == int((~no_episode).sum())


def test_resume_refuses_another_key_or_config(tmp_path, cartpole_trainer):
    run_training(cartpole_trainer, jax.random.key(0), 2, checkpoint_dir=tmp_path, progress=False)
    with pytest.raises(ck.CheckpointError, match="started from key"):
        run_training(
            cartpole_trainer,
            jax.random.key(1),
            4,
            checkpoint_dir=tmp_path,
            progress=False,
            resume=True,
        )
    env, params = make_gymnax("CartPole-v1")
    other = make_train(TINY.replace(learning_rate=1e-4), env, params)
    with pytest.raises(ck.ConfigMismatchError, match="learning_rate: checkpoint has 0.0025"):
        run_training(
            other, jax.random.key(0), 4, checkpoint_dir=tmp_path, progress=False, resume=True
        )


def test_bad_arguments_are_refused(cartpole_trainer):
    with pytest.raises(ValueError, match="total_updates=3 must be a positive multiple"):
        run_training(cartpole_trainer, jax.random.key(0), 3, progress=False)
    with pytest.raises(ValueError, match="resume=True needs a checkpoint_dir"):
        run_training(cartpole_trainer, jax.random.key(0), 2, progress=False, resume=True)


@struct.dataclass
class CounterState:
    t: jax.Array


class NanRewardEnv:
    """Endless episodes whose reward turns NaN from step `nan_from` on (a broken simulator)."""

    nan_from = 40
    default_params = None

    def reset(self, key, params):
        return jnp.zeros(3), CounterState(jnp.int32(0))

    def step(self, key, state, action, params):
        reward = jnp.where(state.t >= self.nan_from, jnp.nan, 1.0)
        false = jnp.bool_(False)
        return jnp.zeros(3), CounterState(state.t + 1), reward, false, false, {}

    def observation_space(self, params):
        return gymnasium.spaces.Box(-1.0, 1.0, (3,), np.float32)

    def action_space(self, params):
        return gymnasium.spaces.Discrete(2)


def test_nan_reward_stops_training_naming_the_loss_and_keeps_the_checkpoint(tmp_path):
    trainer = make_train(TINY, NanRewardEnv())
    # Rollouts of 16 steps: updates 1-2 see steps 0..31, update 3 meets the NaN at step 40.
    with pytest.raises(NonFiniteError) as info:
        run_training(
            trainer, jax.random.key(0), 8, checkpoint_dir=tmp_path, log_dir=tmp_path, progress=False
        )
    message = str(info.value)
    assert "ppo/loss became nan at update 3 (env step 96)" in message
    assert "ppo/value_loss" in message
    assert (
        f"last good checkpoint {checkpoint_path(tmp_path)} (update 2) is left untouched" in message
    )
    restored = ck.load_checkpoint(
        checkpoint_path(tmp_path), jax.eval_shape(trainer.init, jax.random.key(0))
    )
    assert restored.step == 2
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(restored.state.params))
    np.testing.assert_array_equal(read_csv(tmp_path / "metrics.csv")["update"], [1, 2])


@dataclasses.dataclass(frozen=True)
class FakeConfig:
    updates_per_call: int = 1


@struct.dataclass
class FakeState:
    params: dict
    update_step: jax.Array


class ParamsBlowUpTrainer:
    """A stand-in trainer whose loss stays finite while a weight becomes inf at update 3."""

    config = FakeConfig()
    num_updates = 5

    @staticmethod
    def init(key):
        return FakeState({"w": jnp.zeros(2), "b": jnp.zeros(1)}, jnp.int32(0))

    @staticmethod
    def update(state):
        step = state.update_step + 1
        w = jnp.where(step >= 3, jnp.array([1.0, jnp.inf]), state.params["w"] + 1)
        new = FakeState({"w": w, "b": state.params["b"]}, step)
        return new, {"loss": jnp.ones(1), "env_steps": step[None] * 10}


def test_non_finite_parameter_is_named(tmp_path):
    with pytest.raises(
        NonFiniteError,
        match="fake/params/w became nan/inf at update 3 "
        r"\(env step 30\).*\(update 2\) is left untouched",
    ):
        run_training(
            ParamsBlowUpTrainer(), jax.random.key(0), checkpoint_dir=tmp_path, progress=False
        )
    info = ck.read_checkpoint_info(checkpoint_path(tmp_path))
    assert info["step"] == 2 and info["meta"]["algorithm"] == "fake"



def test_progress_bar_counts_updates_and_picks_a_bar_the_kernel_can_draw(monkeypatch):
    import importlib.util

    import tqdm.auto
    import tqdm.std

    from train.io import metrics

    real_find_spec = importlib.util.find_spec

    def kernel(widgets: bool) -> None:
        monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: (
            (real_find_spec("json") if widgets else None) if name == "ipywidgets"
            else real_find_spec(name, *a)))

    kernel(widgets=False)  # tqdm.auto would warn "IProgress not found" in such a notebook
    assert metrics._tqdm_class(disable=False) is tqdm.std.tqdm
    kernel(widgets=True)
    assert metrics._tqdm_class(disable=False) is tqdm.auto.tqdm
    assert metrics._tqdm_class(disable=True) is tqdm.std.tqdm
    kernel(widgets=False)
    sink = metrics.ProgressSink(total=5, disable=False)
    assert sink.bar.postfix == metrics.COMPILING  # the wait before the first chunk, said
    sink.write([{"train/episode_return": 3.0, "train/loss": 0.5},
                {"train/episode_return": float("nan"), "train/loss": 0.25}])
    assert sink.bar.n == 2 and sink.last_return == 3.0
    assert "return=3.0" in sink.bar.postfix and "loss=0.25" in sink.bar.postfix
    assert metrics.COMPILING not in sink.bar.postfix
    sink.bar.close()

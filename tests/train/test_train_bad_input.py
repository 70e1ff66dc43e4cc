"""Bad input on the training side: checkpoint files as untrusted input (fuzzed), leftover
temporary files, and the training guard naming what became non-finite first."""

from __future__ import annotations

import contextlib
import hashlib
import os
import signal
import struct as pystruct

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import serialization

from train.algos.dqn import DQNConfig
from train.io import checkpoint as ck
from train.io.metrics import NonFiniteError, state_non_finite
from train.io.run import checkpoint_path
from train.nodes import probes as tp
from train.nodes.learners import NodeLearner
from train.nodes.trainer import TreeConfig, TreeLearningSetup, train_tree


@contextlib.contextmanager
def deadline(seconds: int):
    """Fail instead of hanging: SIGALRM after `seconds`."""
    def alarm(signum, frame):
        raise TimeoutError(f"did not finish within {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _state():
    return {"w": jnp.arange(6.0).reshape(2, 3), "n": jnp.int32(3), "key": jax.random.key(1)}


def _frame(record: dict) -> bytes:
    payload = serialization.msgpack_serialize(record)
    head = pystruct.pack("<8sIQ32s", ck.MAGIC, ck.FORMAT_VERSION, len(payload),
                         hashlib.sha256(payload).digest())
    return head + payload


def _record(path):
    return serialization.msgpack_restore(path.read_bytes()[ck._HEADER.size:])


# ---------------------------------------------------------------- files that are not files


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.jbt"
    os.mkfifo(fifo)
    with deadline(10), pytest.raises(ck.CheckpointError, match="not a regular file"):
        ck.read_checkpoint_info(fifo)


def test_a_device_and_a_directory_are_refused(tmp_path):
    with deadline(10), pytest.raises(ck.CheckpointError, match="not a regular file"):
        ck.read_checkpoint_info("/dev/zero")
    with pytest.raises(ck.CheckpointError, match="is a directory"):
        ck.read_checkpoint_info(tmp_path)


def test_an_oversized_declared_length_is_refused_before_reading(tmp_path, monkeypatch):
    path = ck.save_checkpoint(tmp_path / "a.jbt", _state(), step=1)
    blob = bytearray(path.read_bytes())
    blob[12:20] = pystruct.pack("<Q", 1 << 62)
    path.write_bytes(bytes(blob))
    with pytest.raises(ck.CorruptCheckpointError, match="over the .*-byte limit"):
        ck.read_checkpoint_info(path)
    monkeypatch.setattr(ck, "MAX_PAYLOAD_BYTES", 16)  # a real file over a smaller limit
    good = ck.save_checkpoint(tmp_path / "b.jbt", _state(), step=1)
    with pytest.raises(ck.CorruptCheckpointError, match="over the 16-byte limit"):
        ck.read_checkpoint_info(good)


# ---------------------------------------------------------------- forged payloads


@pytest.mark.parametrize("change,match", [
    (lambda r: r.pop("meta"), r"lacks key\(s\) \['meta'\]"),
    (lambda r: r.pop("state"), r"lacks key\(s\) \['state'\]"),
    (lambda r: r.update(extra=1), r"unknown key\(s\) \['extra'\]"),
    (lambda r: r.update(step="ten"), "'step' is a str, expected int"),
    (lambda r: r.update(step=True), "'step' is a bool, expected int"),
    (lambda r: r.update(step=-4), "negative step -4"),
    (lambda r: r.update(kind="weights"), "unknown record kind 'weights'"),
    (lambda r: r.update(meta="{not json"), "'meta' is not JSON"),
    (lambda r: r.update(meta="[1, 2]"), "meta is not a JSON object"),
    (lambda r: r.update(key_paths={"key": 3}), "key_paths entries must be strings"),
])
def test_forged_records_get_one_clear_error_each(tmp_path, change, match):
    path = ck.save_checkpoint(tmp_path / "a.jbt", _state(), step=2, meta={"a": 1})
    record = _record(path)
    change(record)
    path.write_bytes(_frame(record))  # a valid checksum: only the schema can refuse it
    with pytest.raises(ck.CorruptCheckpointError, match=match):
        ck.load_checkpoint(path, _state())


def test_fuzzed_checkpoint_files_are_all_refused(tmp_path):
    """Truncations, byte flips and forged headers of a real checkpoint: each is refused with a
    CheckpointError (never another exception, never a hang)."""
    good = ck.save_checkpoint(tmp_path / "good.jbt", _state(), step=3, meta={"m": [1, 2]})
    blob = good.read_bytes()
    rng = np.random.default_rng(0)
    cases = [blob[:n] for n in (0, 5, ck._HEADER.size - 1, ck._HEADER.size, len(blob) - 1)]
    for _ in range(60):
        flipped = bytearray(blob)
        for i in rng.integers(0, len(blob), size=int(rng.integers(1, 4))):
            flipped[i] ^= int(rng.integers(1, 256))
        cases.append(bytes(flipped))
    for length in (0, 1, len(blob), 1 << 40):
        head = pystruct.pack("<8sIQ32s", ck.MAGIC, ck.FORMAT_VERSION, length,
                             hashlib.sha256(blob[ck._HEADER.size:]).digest())
        cases.append(head + blob[ck._HEADER.size:])
    cases.append(blob + b"\0")
    cases.append(pystruct.pack("<8sIQ32s", ck.MAGIC, 99, 0, b"\0" * 32))
    payload = b"\x93\x01\x02\x03"  # valid msgpack, not a record
    cases.append(pystruct.pack("<8sIQ32s", ck.MAGIC, ck.FORMAT_VERSION, len(payload),
                               hashlib.sha256(payload).digest()) + payload)
    path = tmp_path / "case.jbt"
    for i, data in enumerate(cases):
        path.write_bytes(data)
        with deadline(20):
            try:
                ck.load_checkpoint(path, _state())
            except ck.CheckpointError:
                continue
        raise AssertionError(f"case {i} ({len(data)} bytes) was accepted")


# ---------------------------------------------------------------- leftovers of killed writes


def test_orphaned_temporary_files_are_removed_by_the_next_write(tmp_path):
    mine = tmp_path / ".checkpoint.jbt.abc123.tmp"
    mine.write_bytes(b"half a checkpoint")
    other_new = tmp_path / ".other.jbt.def.tmp"
    other_new.write_bytes(b"maybe being written right now")
    other_old = tmp_path / ".other.jbt.old.tmp"
    other_old.write_bytes(b"left long ago")
    old = os.path.getmtime(other_old) - ck.ORPHAN_AGE_SECONDS - 5
    os.utime(other_old, (old, old))
    ck.save_checkpoint(tmp_path / "checkpoint.jbt", _state(), step=1)
    assert not mine.exists() and not other_old.exists()
    assert other_new.exists()  # another file's write that may still be running is left alone
    assert sorted(p.name for p in tmp_path.iterdir()) == [".other.jbt.def.tmp", "checkpoint.jbt"]


# ---------------------------------------------------------------- the training guard

SMALL_DQN = DQNConfig(widths=(8,), learning_starts=10_000, batch_size=8, buffer_size=512,
                      gradient_steps=1, target_update_interval=64)
CONFIG = TreeConfig(num_worlds=4, rollout_steps=4, total_steps=4 * 4 * 8, updates_per_call=1,
                    pool_size=4)


def _poisoned_world(field: str, after: int):
    """The side world whose observation `field` turns NaN from tick `after` on."""
    base = tp.side_world(8)

    def step(key, state, command):
        obs, state, _, term, trunc, _ = base.step(key, state, command)
        bad = obs["t"] >= after
        obs = {**obs, field: jnp.where(bad, jnp.nan, obs[field]).astype(obs[field].dtype)}
        return obs, state, term, trunc

    from train.envs.worlds import FunctionalWorlds

    return FunctionalWorlds(base.reset, step, base.command, base.time_limit)


def test_a_non_finite_observation_is_named_with_its_update(tmp_path):
    setup = TreeLearningSetup(tp.side_tree(), _poisoned_world("hit", 6),
                              {"Side": NodeLearner(SMALL_DQN, tp.hit_reward)}, CONFIG)
    with pytest.raises(NonFiniteError, match=r"tree/observation/hit became nan/inf at update 2"):
        train_tree(setup, jax.random.key(0), checkpoint_dir=tmp_path, progress=False)


def test_a_nan_reward_in_the_replay_buffer_keeps_the_last_checkpoint_clean(tmp_path):
    """A NaN reward stored before learning starts (no loss can show it) is caught by the guard;
    the last checkpoint holds no NaN, and resuming with a sound reward continues from it."""

    def reward_nan_late(obs, next_obs, node):
        return jnp.where(obs["t"] >= 5, jnp.nan, tp.hit_reward(obs, next_obs, node))

    def setup_with(reward):
        return TreeLearningSetup(tp.side_tree(), tp.side_world(8),
                                 {"Side": NodeLearner(SMALL_DQN, reward)}, CONFIG)

    key = jax.random.key(1)
    with pytest.raises(NonFiniteError, match=r"tree/Side/reward became nan/inf at update 2"
                       r".*\(update 1\) is left untouched"):
        train_tree(setup_with(reward_nan_late), key, checkpoint_dir=tmp_path, progress=False)
    saved = checkpoint_path(tmp_path)
    info = ck.read_checkpoint_info(saved)
    assert info["step"] == 1
    trainer_state = train_tree(setup_with(tp.hit_reward), key, checkpoint_dir=tmp_path,
                               progress=False, resume=True).state
    assert not state_non_finite(trainer_state)
    assert int(trainer_state.update_step) == CONFIG.num_updates
    assert int(trainer_state.nodes["Side"].buffer.size) > 0


def test_atomic_writes_keep_the_file_mode(tmp_path):
    """A resumed run rewrites metrics.csv atomically; the file keeps its mode (mkstemp's 0600
    would otherwise replace it), and a new file gets what the umask gives a plain write."""
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    fresh = ck.write_atomic(tmp_path / "fresh.txt", b"y")
    assert (fresh.stat().st_mode & 0o777) == (plain.stat().st_mode & 0o777)
    os.chmod(fresh, 0o640)
    ck.write_atomic(fresh, b"z")
    assert (fresh.stat().st_mode & 0o777) == 0o640

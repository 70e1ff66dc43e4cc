"""Checkpoint files: round trips, atomic writes under a crash, every refusal naming its cause."""

from __future__ import annotations

import dataclasses
import hashlib
import struct as pystruct

import gymnasium
import jax
import jax.numpy as jnp
import msgpack
import numpy as np
import optax
import pytest
from flax import struct

from train.io import checkpoint as ck


@struct.dataclass
class ToyState:
    params: dict
    opt_state: object
    key: jax.Array
    step: jax.Array
    width: int = struct.field(pytree_node=False, default=3)


@dataclasses.dataclass(frozen=True)
class ToyConfig:
    learning_rate: float = 1e-3
    widths: tuple[int, ...] = (4, 3)
    anneal: bool = True


def make_state(seed: int, width: int = 3) -> ToyState:
    key = jax.random.key(seed)
    k1, k2 = jax.random.split(key)
    params = {"dense": {"kernel": jax.random.normal(k1, (4, width)), "bias": jnp.zeros(width)}}
    return ToyState(params, optax.adam(1e-3).init(params), k2, jnp.int32(7 + seed), width)


def assert_same(a, b) -> None:
    leaves_a, tree_a = jax.tree.flatten(a)
    leaves_b, tree_b = jax.tree.flatten(b)
    assert tree_a == tree_b
    for x, y in zip(leaves_a, leaves_b, strict=True):
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            assert y.dtype == x.dtype
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        assert np.asarray(x).dtype == np.asarray(y).dtype


def test_round_trip_restores_every_leaf_key_step_config_and_meta(tmp_path):
    state = make_state(1)
    path = ck.save_checkpoint(
        tmp_path / "a.jbt", state, step=40, config=ToyConfig(), meta={"k": [1]}
    )
    restored = ck.load_checkpoint(path, make_state(2), config=ToyConfig())
    assert_same(restored.state, state)
    assert restored.step == 40
    assert restored.config["learning_rate"] == 1e-3 and restored.config["widths"] == [4, 3]
    assert restored.meta == {"k": [1]}
    # The restored key draws the same numbers as the saved one.
    np.testing.assert_array_equal(
        jax.random.uniform(restored.state.key, (3,)), jax.random.uniform(state.key, (3,))
    )


def test_shape_only_template_from_eval_shape(tmp_path):
    state = make_state(3)
    ck.save_checkpoint(tmp_path / "a.jbt", state, step=1)
    template = jax.eval_shape(lambda: make_state(0))
    assert_same(ck.load_checkpoint(tmp_path / "a.jbt", template).state, state)


def test_crash_mid_write_leaves_previous_checkpoint_intact(tmp_path, monkeypatch):
    path = tmp_path / "run" / "latest.jbt"
    old = make_state(1)
    ck.save_checkpoint(path, old, step=10)
    before = path.read_bytes()

    def write_half_then_die(handle, data):
        handle.write(data[: len(data) // 2])
        handle.flush()
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(ck, "_write_all", write_half_then_die)
    with pytest.raises(OSError, match="simulated"):
        ck.save_checkpoint(path, make_state(2), step=20)
    assert path.read_bytes() == before
    assert_same(ck.load_checkpoint(path, make_state(0)).state, old)
    assert [p.name for p in path.parent.iterdir()] == ["latest.jbt"]  # no temp file left behind


def test_torn_file_is_refused_as_truncated(tmp_path):
    path = ck.save_checkpoint(tmp_path / "a.jbt", make_state(1), step=1)
    blob = path.read_bytes()
    path.write_bytes(blob[: len(blob) - 100])
    with pytest.raises(ck.CorruptCheckpointError, match=r"a\.jbt.*truncated"):
        ck.load_checkpoint(path, make_state(0))
    path.write_bytes(blob[:20])
    with pytest.raises(ck.CorruptCheckpointError, match="shorter than the"):
        ck.load_checkpoint(path, make_state(0))


def test_flipped_byte_is_refused_by_checksum(tmp_path):
    path = ck.save_checkpoint(tmp_path / "a.jbt", make_state(1), step=1)
    blob = bytearray(path.read_bytes())
    blob[-5] ^= 0xFF
    path.write_bytes(bytes(blob))
    with pytest.raises(ck.CorruptCheckpointError, match=r"a\.jbt: checksum mismatch"):
        ck.load_checkpoint(path, make_state(0))


def test_other_file_is_refused_by_magic(tmp_path):
    path = tmp_path / "weights.pkl"
    path.write_bytes(b"\x80\x04" + bytes(100))
    with pytest.raises(ck.CorruptCheckpointError, match="not a jaxbt checkpoint"):
        ck.load_checkpoint(path, make_state(0))
    with pytest.raises(ck.CheckpointError, match="no such file"):
        ck.load_checkpoint(tmp_path / "missing.jbt", make_state(0))


def _reframe(payload: bytes, version: int = ck.FORMAT_VERSION) -> bytes:
    digest = hashlib.sha256(payload).digest()
    return pystruct.pack("<8sIQ32s", ck.MAGIC, version, len(payload), digest) + payload


def test_other_format_version_is_refused(tmp_path):
    path = ck.save_checkpoint(tmp_path / "a.jbt", make_state(1), step=1)
    payload = path.read_bytes()[pystruct.calcsize("<8sIQ32s") :]
    path.write_bytes(_reframe(payload, version=99))
    with pytest.raises(
        ck.CheckpointVersionError, match=r"a\.jbt: format version 99.*reads version 1"
    ):
        ck.load_checkpoint(path, make_state(0))


def test_config_mismatch_lists_the_differing_fields(tmp_path):
    path = ck.save_checkpoint(tmp_path / "a.jbt", make_state(1), step=1, config=ToyConfig())
    other = ToyConfig(learning_rate=3e-4, widths=(4, 4))
    with pytest.raises(ck.ConfigMismatchError) as info:
        ck.load_checkpoint(path, make_state(0), config=other)
    message = str(info.value)
    assert "a.jbt" in message
    assert "learning_rate: checkpoint has 0.001, given 0.0003" in message
    assert "widths: checkpoint has [4, 3], given [4, 4]" in message
    assert "anneal" not in message
    ck.load_checkpoint(path, make_state(0), config=None)  # None skips the check


def test_structure_mismatch_names_leaf_paths_and_shapes(tmp_path):
    path = ck.save_checkpoint(tmp_path / "a.jbt", make_state(1), step=1)
    wider = make_state(0, width=5)
    with pytest.raises(ck.StructureMismatchError) as info:
        ck.load_checkpoint(path, wider)
    message = str(info.value)
    assert "params/dense/kernel: shape (4, 3) in checkpoint, state expects (4, 5)" in message
    assert "params/dense/bias: shape (3,) in checkpoint, state expects (5,)" in message

    extra = make_state(0).replace(
        params={"dense": make_state(0).params["dense"], "head": jnp.ones(2)}
    )
    with pytest.raises(ck.StructureMismatchError, match="params/head: missing from checkpoint"):
        ck.load_checkpoint(path, extra)

    as_f16 = jax.tree.map(
        lambda x: x.astype(jnp.float16) if x.dtype == jnp.float32 else x, make_state(0)
    )
    with pytest.raises(
        ck.StructureMismatchError, match="dtype float32 in checkpoint, state expects float16"
    ):
        ck.load_checkpoint(path, as_f16)


def test_params_file_is_not_a_training_state(tmp_path):
    path = ck.save_params(tmp_path / "p.jbt", make_state(1).params, {"node": "fight"})
    with pytest.raises(ck.CheckpointError, match="not a training state"):
        ck.load_checkpoint(path, make_state(0))


def test_payload_is_data_only_an_object_array_is_refused(tmp_path):
    """A forged file with a valid checksum cannot smuggle objects: numpy refuses object buffers."""
    forged_array = msgpack.ExtType(1, msgpack.packb(((2,), b"O", b"\x00" * 16)))
    payload = msgpack.packb(
        {"kind": "params", "meta": "{}", "key_paths": {}, "params": forged_array}
    )
    path = tmp_path / "forged.jbt"
    path.write_bytes(_reframe(payload))
    with pytest.raises(ck.CorruptCheckpointError, match="payload does not decode"):
        ck.load_params(path)


SPACES = {
    "observation_space": gymnasium.spaces.Box(-1.0, 1.0, (4,), np.float32),
    "action_space": gymnasium.spaces.Discrete(3),
}


def test_params_round_trip_with_spaces_recorded(tmp_path):
    params = make_state(1).params
    path = ck.save_params(tmp_path / "node.jbt", params, {**SPACES, "widths": (64, 64)})
    loaded, meta = ck.load_params(path, expect_meta=SPACES)
    assert_same(loaded, params)
    assert meta["action_space"] == {"space": "Discrete", "n": 3, "start": 0}
    assert meta["widths"] == [64, 64]
    restored, _ = ck.load_params(path, jax.eval_shape(lambda: params))
    assert_same(restored, params)


def test_params_for_another_space_are_refused(tmp_path):
    path = ck.save_params(tmp_path / "node.jbt", make_state(1).params, SPACES)
    wrong = {**SPACES, "action_space": gymnasium.spaces.MultiDiscrete([3, 2])}
    with pytest.raises(ck.MetaMismatchError) as info:
        ck.load_params(path, expect_meta=wrong)
    assert "node.jbt" in str(info.value)
    message = str(info.value)
    assert "action_space.space: checkpoint has 'Discrete', expected 'MultiDiscrete'" in message
    with pytest.raises(
        ck.MetaMismatchError, match=r"observation_space.shape: checkpoint has \[4\], expected \[5\]"
    ):
        ck.load_params(path, expect_meta={"observation_space": gymnasium.spaces.Box(-1, 1, (5,))})
    with pytest.raises(ck.MetaMismatchError, match="algorithm: not recorded"):
        ck.load_params(path, expect_meta={"algorithm": "dqn"})


def test_describe_space_is_equal_for_equal_spaces():
    a = gymnasium.spaces.Dict(
        {"x": gymnasium.spaces.Box(0, 1, (2,)), "n": gymnasium.spaces.Discrete(4)}
    )
    b = gymnasium.spaces.Dict(
        {"x": gymnasium.spaces.Box(0, 1, (2,)), "n": gymnasium.spaces.Discrete(4)}
    )
    assert ck.describe_space(a) == ck.describe_space(b)
    assert ck.describe_space(gymnasium.spaces.Discrete(4)) != ck.describe_space(
        gymnasium.spaces.Discrete(5)
    )
    with pytest.raises(TypeError, match="not a gymnasium space"):
        ck.describe_space((4,))


def test_weak_types_survive_so_a_resumed_jit_is_not_recompiled(tmp_path):
    state = {"f": jnp.zeros(3) + 1, "t": jnp.full((2,), 5), "strong": jnp.zeros(2, jnp.int32)}
    assert jax.typeof(state["t"]).weak_type and not jax.typeof(state["strong"]).weak_type
    ck.save_checkpoint(tmp_path / "a.jbt", state, step=0)
    for template in (state, jax.eval_shape(lambda: state)):
        restored = ck.load_checkpoint(tmp_path / "a.jbt", template).state
        assert jax.tree.map(lambda x: jax.typeof(x), restored) == jax.tree.map(jax.typeof, state)

"""Checkpoints of a whole training state, and of one policy's parameters, as checked msgpack files.

A file is a fixed header (magic bytes, format version, payload length, SHA-256 of the payload)
followed by a msgpack payload written with `flax.serialization`. The payload is plain data (dicts,
lists, numbers, strings and raw array buffers); restoring it runs no code, unlike pickle, so a
checkpoint from elsewhere can be opened safely: the worst a bad file can do is be refused.

Writes are atomic: the bytes go to a temporary file in the same directory, are fsynced, and then
`os.replace` puts the file in place, so a crash mid-write leaves the previous checkpoint intact;
temporary files a killed write left behind are removed by the next write to that folder.

A file is untrusted input: only a regular file is opened, its payload length is read from the
header and checked against `MAX_PAYLOAD_BYTES` and the file's size before the payload is read,
and every key of the decoded record is checked for presence and type (one clear error each).
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import os
import stat
import struct as _struct
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization, traverse_util

MAGIC = b"JAXBTCKP"
FORMAT_VERSION = 1
_HEADER = _struct.Struct("<8sIQ32s")  # magic, format version, payload length, sha256(payload)
_MAX_LISTED = 12  # differences listed in an error message before "... and N more"
MAX_PAYLOAD_BYTES = 8 << 30
"""The largest payload a checkpoint may declare (a replay buffer of millions of transitions fits);
a header asking for more is refused before anything is read."""
ORPHAN_AGE_SECONDS = 600.0
"""A temporary file of another checkpoint this old is taken to be left by a killed write."""
_RECORD_SCHEMA: dict[str, dict[str, tuple[type, ...]]] = {
    "trainer_state": {"kind": (str,), "step": (int,), "config_type": (str, type(None)),
                      "config": (str, type(None)), "meta": (str,), "key_paths": (dict,),
                      "state": (dict, list, type(None))},
    "params": {"kind": (str,), "meta": (str,), "key_paths": (dict,), "params": (dict, list)},
}


class CheckpointError(ValueError):
    """A checkpoint file cannot be used; the message names the file and the reason."""


class CorruptCheckpointError(CheckpointError):
    """The file is truncated, is not a checkpoint, or its checksum does not match."""


class CheckpointVersionError(CheckpointError):
    """The file was written with a format version this code does not read."""


class ConfigMismatchError(CheckpointError):
    """The checkpoint was written by a run with a different config."""


class StructureMismatchError(CheckpointError):
    """The stored tree does not have the leaves, shapes or dtypes of the state it should fill."""


class MetaMismatchError(CheckpointError):
    """Recorded metadata (e.g. a policy's observation or action space) is not the one expected."""


class Checkpoint(NamedTuple):
    """What `load_checkpoint` returns."""

    state: Any
    step: int
    config: dict | None
    meta: dict


# ---------------------------------------------------------------- JSON for configs and metadata


def to_jsonable(value: Any) -> Any:
    """A JSON-compatible copy of a config value (dataclasses, enums, tuples, arrays, spaces)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
        return {"__type__": type(value).__qualname__, **fields}
    if isinstance(value, enum.Enum):
        return f"{type(value).__qualname__}.{value.name}"
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        return value if np.isfinite(value) else repr(value)
    if isinstance(value, np.generic | np.ndarray | jax.Array):
        return to_jsonable(np.asarray(value).tolist())
    space = _describe_space_or_none(value)
    if space is not None:
        return space
    return repr(value)


def describe_space(space: Any) -> dict:
    """A JSON description of a gymnasium space, equal for equal spaces (refuses wrong policies)."""
    described = _describe_space_or_none(space)
    if described is None:
        raise TypeError(f"describe_space: {type(space).__name__} is not a gymnasium space")
    return described


def _describe_space_or_none(space: Any) -> dict | None:
    try:
        from gymnasium import spaces
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return None
    if isinstance(space, spaces.Discrete):
        return {"space": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.MultiDiscrete):
        return {"space": "MultiDiscrete", "nvec": np.asarray(space.nvec).tolist()}
    if isinstance(space, spaces.MultiBinary):
        return {"space": "MultiBinary", "n": np.asarray(space.n).tolist()}
    if isinstance(space, spaces.Box):
        return {
            "space": "Box",
            "shape": list(space.shape),
            "dtype": str(space.dtype),
            "low": to_jsonable(space.low),
            "high": to_jsonable(space.high),
        }
    if isinstance(space, spaces.Dict):
        return {"space": "Dict", "spaces": {k: describe_space(v) for k, v in space.spaces.items()}}
    if isinstance(space, spaces.Tuple):
        return {"space": "Tuple", "spaces": [describe_space(v) for v in space.spaces]}
    return None


def _json_diff(saved: Any, given: Any, prefix: str = "", other: str = "given") -> list[str]:
    """Human-readable differences between two JSON trees, one line per differing field."""
    if isinstance(saved, dict) and isinstance(given, dict):
        lines = []
        for key in sorted(set(saved) | set(given)):
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in given:
                lines.append(f"{name}: in checkpoint ({saved[key]!r}), not {other}")
            elif key not in saved:
                lines.append(f"{name}: not in checkpoint, {other} {given[key]!r}")
            else:
                lines.extend(_json_diff(saved[key], given[key], name, other))
        return lines
    if saved != given:
        return [f"{prefix or '<root>'}: checkpoint has {saved!r}, {other} {given!r}"]
    return []


def _listing(lines: list[str]) -> str:
    shown = lines[:_MAX_LISTED]
    more = f"\n  ... and {len(lines) - len(shown)} more" if len(lines) > len(shown) else ""
    return "".join(f"\n  {line}" for line in shown) + more


# ---------------------------------------------------------------- file format


def _write_all(handle: Any, data: bytes) -> None:
    """Write every byte of `data` (a seam the tests replace to simulate a crash mid-write)."""
    handle.write(data)


def write_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` so that readers see the old file or the new one, never a torn one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_orphans(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _file_mode(path))  # mkstemp makes 0600; keep what a plain write gives
        with os.fdopen(fd, "wb") as handle:
            _write_all(handle, data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    _fsync_directory(path.parent)
    return path


def _file_mode(path: Path) -> int:
    """The mode of the file being replaced, or the one the umask gives a new file."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def remove_orphans(path: str | os.PathLike) -> list[Path]:
    """Delete temporary files killed writes left beside `path`: every one of `path`'s own (a
    write to the same file cannot be running beside this one) and other checkpoints' older
    than `ORPHAN_AGE_SECONDS`. Returns what was removed."""
    path = Path(path)
    removed = []
    now = time.time()
    for tmp in path.parent.glob(".*.tmp"):
        mine = tmp.name.startswith(f".{path.name}.")
        try:
            old = now - tmp.stat().st_mtime > ORPHAN_AGE_SECONDS
            if (mine or old) and tmp.is_file():
                tmp.unlink()
                removed.append(tmp)
        except OSError:  # gone already, or not ours to remove
            continue
    return removed


def _fsync_directory(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # some platforms cannot open directories; the rename is still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _frame(payload: bytes) -> bytes:
    digest = hashlib.sha256(payload).digest()
    return _HEADER.pack(MAGIC, FORMAT_VERSION, len(payload), digest) + payload


def _read_payload(path: Path) -> dict:
    """Read and verify a checkpoint file, returning its decoded, schema-checked payload dict."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {path}: no such file") from None
    except OSError as err:
        raise CheckpointError(f"checkpoint {path}: cannot be read ({err.strerror})") from None
    if stat.S_ISDIR(info.st_mode):
        raise CheckpointError(f"checkpoint {path}: is a directory, not a checkpoint file")
    if not stat.S_ISREG(info.st_mode):
        raise CheckpointError(f"checkpoint {path}: not a regular file (a FIFO, device or socket)")
    try:
        with open(path, "rb") as handle:
            header = handle.read(_HEADER.size)
            if len(header) < _HEADER.size:
                raise CorruptCheckpointError(
                    f"checkpoint {path}: truncated ({len(header)} bytes, "
                    f"shorter than the {_HEADER.size}-byte header)")
            magic, version, length, digest = _HEADER.unpack(header)
            if magic != MAGIC:
                raise CorruptCheckpointError(
                    f"checkpoint {path}: not a jaxbt checkpoint (bad magic bytes {magic!r})")
            if version != FORMAT_VERSION:
                raise CheckpointVersionError(
                    f"checkpoint {path}: format version {version}, this code reads version "
                    f"{FORMAT_VERSION}")
            if length > MAX_PAYLOAD_BYTES:
                raise CorruptCheckpointError(
                    f"checkpoint {path}: header declares a {length}-byte payload, over the "
                    f"{MAX_PAYLOAD_BYTES}-byte limit")
            on_disk = info.st_size - _HEADER.size
            if on_disk != length:
                raise CorruptCheckpointError(
                    f"checkpoint {path}: truncated or padded "
                    f"(payload is {on_disk} bytes, header says {length})")
            payload = handle.read(length + 1)
    except OSError as err:
        raise CheckpointError(f"checkpoint {path}: cannot be read ({err.strerror})") from None
    if len(payload) != length:
        raise CorruptCheckpointError(
            f"checkpoint {path}: truncated or padded "
            f"(payload is {len(payload)} bytes, header says {length})")
    if hashlib.sha256(payload).digest() != digest:
        raise CorruptCheckpointError(f"checkpoint {path}: checksum mismatch (the file is corrupt)")
    try:
        decoded = serialization.msgpack_restore(payload)
    except Exception as err:  # checksum matched, so this is a writer bug or a forged file
        raise CorruptCheckpointError(f"checkpoint {path}: payload does not decode ({err})") from err
    return _check_record(path, decoded)


def _check_record(path: Path, record: Any) -> dict:
    """Refuse a decoded payload whose keys or types are not a checkpoint record's."""
    if not isinstance(record, dict) or "kind" not in record:
        raise CorruptCheckpointError(f"checkpoint {path}: payload is not a checkpoint record")
    kind = record["kind"]
    if kind not in _RECORD_SCHEMA:
        raise CorruptCheckpointError(
            f"checkpoint {path}: unknown record kind {kind!r} (known: {sorted(_RECORD_SCHEMA)})")
    schema = _RECORD_SCHEMA[kind]
    missing = sorted(set(schema) - set(record))
    if missing:
        raise CorruptCheckpointError(f"checkpoint {path}: record lacks key(s) {missing}")
    extra = sorted(str(k) for k in set(record) - set(schema))
    if extra:
        raise CorruptCheckpointError(f"checkpoint {path}: record has unknown key(s) {extra}")
    for key, types in schema.items():
        value = record[key]
        if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
            want = " or ".join(t.__name__ for t in types)
            raise CorruptCheckpointError(
                f"checkpoint {path}: record key {key!r} is a {type(value).__name__}, "
                f"expected {want}")
    if kind == "trainer_state" and record["step"] < 0:
        raise CorruptCheckpointError(f"checkpoint {path}: negative step {record['step']}")
    for key, impl in record["key_paths"].items():
        if not isinstance(key, str) or not isinstance(impl, str):
            raise CorruptCheckpointError(f"checkpoint {path}: key_paths entries must be "
                                         f"strings, got {key!r}: {impl!r}")
    for key in ("meta", "config"):
        if record.get(key) is not None:
            try:
                value = json.loads(record[key])
            except ValueError as err:
                raise CorruptCheckpointError(
                    f"checkpoint {path}: record key {key!r} is not JSON ({err})") from None
            if key == "meta" and not isinstance(value, dict):
                raise CorruptCheckpointError(f"checkpoint {path}: meta is not a JSON object")
    return record


# ---------------------------------------------------------------- trees with PRNG keys


def _path_name(path: tuple) -> str:
    parts = []
    for entry in path:
        key = getattr(entry, "key", getattr(entry, "idx", getattr(entry, "name", entry)))
        parts.append(str(key))
    return "/".join(parts)


def _is_prng(leaf: Any) -> bool:
    dtype = getattr(leaf, "dtype", None)
    return dtype is not None and jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key)


def _encode_tree(tree: Any) -> tuple[Any, dict[str, str]]:
    """State dict -> (msgpack-ready tree of numpy leaves, {path: PRNG impl} for key leaves)."""
    key_impls: dict[str, str] = {}

    def encode(path: tuple, leaf: Any) -> Any:
        if _is_prng(leaf):
            key_impls[_path_name(path)] = str(jax.random.key_impl(leaf))
            return np.asarray(jax.random.key_data(leaf))
        if isinstance(leaf, jax.Array):
            return np.asarray(leaf)
        return leaf

    encoded = jax.tree_util.tree_map_with_path(encode, serialization.to_state_dict(tree))
    return encoded, key_impls


def _flat(tree: Any) -> dict[str, Any]:
    if not isinstance(tree, dict):
        return {"<root>": tree}
    flat = traverse_util.flatten_dict(tree, keep_empty_nodes=True)
    return {"/".join(map(str, k)): v for k, v in flat.items()}


def _leaf_signature(leaf: Any) -> tuple[tuple[int, ...], str] | None:
    if leaf is traverse_util.empty_node:
        return None
    dtype = getattr(leaf, "dtype", None)
    if dtype is None:
        return tuple(np.shape(leaf)), type(leaf).__name__
    if jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key):
        return tuple(leaf.shape), str(dtype)
    return tuple(leaf.shape), str(np.dtype(dtype))


def _check_structure(path: Path, stored: Any, template: Any) -> None:
    expected = _flat(serialization.to_state_dict(template))
    found = _flat(stored)
    missing, extra = sorted(set(expected) - set(found)), sorted(set(found) - set(expected))
    problems = [f"{name}: missing from checkpoint" for name in missing]
    problems += [f"{name}: in checkpoint, not in the state" for name in extra]
    for name in sorted(set(expected) & set(found)):
        want, have = _leaf_signature(expected[name]), _leaf_signature(found[name])
        if want is None or have is None:
            if (want is None) != (have is None):
                problems.append(f"{name}: an empty node on one side only")
        elif want[0] != have[0]:
            problems.append(f"{name}: shape {have[0]} in checkpoint, state expects {want[0]}")
        elif want[1] != have[1] and not _both_python_numbers(want[1], have[1]):
            problems.append(f"{name}: dtype {have[1]} in checkpoint, state expects {want[1]}")
    if problems:
        raise StructureMismatchError(
            f"checkpoint {path}: its tree does not match the state to restore:{_listing(problems)}"
        )


def _both_python_numbers(want: str, have: str) -> bool:
    """A Python scalar leaf and a 0-d array of the same kind restore into each other."""
    numbers = {"int", "float", "bool", "int32", "int64", "float32", "float64"}
    return want in numbers and have in numbers and ("int" in want) == ("int" in have)


def _decode_keys(path: Path, stored: Any, key_impls: dict[str, str]) -> Any:
    """Wrap the raw key data stored at `key_impls`' paths back into typed PRNG key arrays."""

    def decode(leaf_path: tuple, leaf: Any) -> Any:
        name = _path_name(leaf_path)
        impl = key_impls.get(name)
        if impl is None:
            return leaf
        try:
            return jax.random.wrap_key_data(jnp.asarray(leaf), impl=impl)
        except Exception as err:
            message = f"checkpoint {path}: {name}: bad PRNG key data ({err})"
            raise StructureMismatchError(message) from err

    return jax.tree_util.tree_map_with_path(decode, stored)


def _restore_into(path: Path, template: Any, stored: Any, key_impls: dict[str, str]) -> Any:
    decoded = _decode_keys(path, stored, key_impls)
    _check_structure(path, decoded, template)
    restored = serialization.from_state_dict(template, decoded)
    return jax.tree_util.tree_map(_as_template_leaf, template, restored)


def _as_template_leaf(template_leaf: Any, value: Any) -> jax.Array:
    """A device array of `value`, weakly typed where the template's leaf is.

    Weak types are part of a jitted function's signature: restoring a weak leaf as a strong one
    would make the resumed run compile its update again (and could change type promotion).
    """
    array = jnp.asarray(value)
    if getattr(template_leaf, "weak_type", False) or (
        isinstance(template_leaf, jax.Array) and jax.typeof(template_leaf).weak_type
    ):
        array = _weakly_typed(array)
    return array


def _weakly_typed(array: jax.Array) -> jax.Array:
    """`array` as a weakly typed array, built from a Python scalar's weak zero (weak types
    exist only for the default dtypes; others are returned as they are)."""
    zero = 0.0 if jnp.issubdtype(array.dtype, jnp.floating) else 0
    base = jax.lax.full_like(jnp.asarray(zero), 0, shape=array.shape)
    if base.dtype != array.dtype:
        return array
    return base.at[...].set(array)


# ---------------------------------------------------------------- whole training state


def save_checkpoint(
    path: str | os.PathLike,
    state: Any,
    *,
    step: int,
    config: Any = None,
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Atomically write `state` (any pytree, e.g. a TrainerState), its step, config and metadata."""
    encoded, key_impls = _encode_tree(jax.device_get(state))
    record = {
        "kind": "trainer_state",
        "step": int(step),
        "config_type": None if config is None else type(config).__qualname__,
        "config": None if config is None else json.dumps(to_jsonable(config), sort_keys=True),
        "meta": json.dumps(to_jsonable(dict(meta or {})), sort_keys=True),
        "key_paths": key_impls,
        "state": encoded,
    }
    return write_atomic(path, _frame(serialization.msgpack_serialize(record)))


def load_checkpoint(path: str | os.PathLike, template: Any, *, config: Any = None) -> Checkpoint:
    """Read a checkpoint into the structure of `template` (a state or `jax.eval_shape` of one).

    Refuses, with the file named, a corrupt or truncated file, another format version, a
    different `config` (listing the differing fields; pass None to skip the check) and a tree
    whose leaf paths, shapes or dtypes differ from `template`'s.
    """
    path = Path(path)
    record = _read_payload(path)
    if record["kind"] != "trainer_state":
        raise CheckpointError(f"checkpoint {path}: holds {record['kind']!r}, not a training state")
    saved_config = None if record["config"] is None else json.loads(record["config"])
    if config is not None:
        given = to_jsonable(config)
        if saved_config is None:
            raise ConfigMismatchError(f"checkpoint {path}: saved without a config, one was given")
        differences = _json_diff(saved_config, json.loads(json.dumps(given)))
        if differences:
            raise ConfigMismatchError(
                f"checkpoint {path}: written with a different config:{_listing(differences)}"
            )
    state = _restore_into(path, template, record["state"], dict(record["key_paths"]))
    return Checkpoint(state, int(record["step"]), saved_config, json.loads(record["meta"]))


def read_checkpoint_info(path: str | os.PathLike) -> dict:
    """The step, config and metadata of a checkpoint, verified but without restoring its state."""
    path = Path(path)
    record = _read_payload(path)
    return {
        "kind": record["kind"],
        "format_version": FORMAT_VERSION,
        "step": record.get("step"),
        "config": None if record.get("config") is None else json.loads(record["config"]),
        "meta": json.loads(record["meta"]),
    }


# ---------------------------------------------------------------- one policy's parameters


def save_params(path: str | os.PathLike, params: Any, meta: Mapping[str, Any]) -> Path:
    """Atomically write one policy's parameters with metadata (e.g. its spaces, network widths).

    Gymnasium spaces in `meta` are recorded with `describe_space`, so `load_params(expect_meta=...)`
    can refuse the weights for a node whose observation or action space differs.
    """
    encoded, key_impls = _encode_tree(jax.device_get(params))
    record = {
        "kind": "params",
        "meta": json.dumps(to_jsonable(dict(meta)), sort_keys=True),
        "key_paths": key_impls,
        "params": encoded,
    }
    return write_atomic(path, _frame(serialization.msgpack_serialize(record)))


def load_params(
    path: str | os.PathLike,
    template: Any = None,
    *,
    expect_meta: Mapping[str, Any] | None = None,
) -> tuple[Any, dict]:
    """Read parameters saved by `save_params`; returns `(params, meta)`.

    With `template`, the tree is checked against it (paths, shapes, dtypes) and restored into its
    structure; without, the stored nested dict of arrays is returned. Every key of `expect_meta`
    must equal the recorded value (spaces compared by their `describe_space`), or it is refused.
    """
    path = Path(path)
    record = _read_payload(path)
    if record["kind"] != "params":
        raise CheckpointError(f"checkpoint {path}: holds {record['kind']!r}, not policy parameters")
    meta = json.loads(record["meta"])
    if expect_meta is not None:
        expected = json.loads(json.dumps(to_jsonable(dict(expect_meta))))
        differences = []
        for key, value in expected.items():
            if key not in meta:
                differences.append(f"{key}: not recorded in the file, expected {value!r}")
            else:
                differences.extend(_json_diff(meta[key], value, key, "expected"))
        if differences:
            listing = _listing(differences)
            raise MetaMismatchError(f"params {path}: recorded metadata differs:{listing}")
    key_impls = dict(record["key_paths"])
    if template is None:
        decoded = _decode_keys(path, record["params"], key_impls)
        params = jax.tree_util.tree_map(jnp.asarray, decoded)
    else:
        params = _restore_into(path, template, record["params"], key_impls)
    return params, meta

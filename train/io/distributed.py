"""Training past one device (`jax.sharding`) and past one process (`jax.distributed`).

The world batch is split over a one-axis device mesh named `worlds`; everything else is
replicated. A trainer's state class names the fields whose leaves all lead with the world
batch (`world_fields`: a flat run's `env`, a tree run's rollout `carry`). Parameters, optimiser
states, replay buffers (a ring over (tick, world) pairs compacted to the ticked ones, so no axis
of theirs belongs to a world), the pool of fresh worlds, keys and counters are replicated.
`MeshTrainer` jits the trainer's `init` and `update` with these shardings (GSPMD, no pmap): XLA
partitions the vmapped rollout over the devices and inserts the all-reduce that averages every
gradient over the world shards, so N devices compute what one device computes, up to float
reassociation.

Across processes (`initialize`: one process per GPU, or several CPU processes talking through
gloo), the mesh spans every process's devices; each process steps its share of the worlds and
holds a copy of the replicated rest. `MeshTrainer.gather` brings a state back to every host
(a collective: all processes call it at the same point), and `MeshTrainer.place` puts a host
state on the mesh again. `training_mesh` is the one piece of context: a block within which
`run_training` calls given no mesh use one (so a command can scale an experiment's rows
without threading a mesh through every runner).
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import re
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.extend.backend import clear_backends
from jax.sharding import Mesh, NamedSharding, PartitionSpec

WORLD_AXIS = "worlds"
HEARTBEAT_TIMEOUT_S = 30
"""Seconds without a heartbeat after which the coordinator declares a process dead and stops
the others (a process that exits is noticed at once by the next collective)."""
INIT_TIMEOUT_S = 120
"""Seconds `initialize` waits for every process to join."""

_MESH: contextvars.ContextVar[Mesh | None] = contextvars.ContextVar("training_mesh",
                                                                     default=None)


class ProcessLostError(ConnectionError):
    """A collective of a multi-process run failed: another process stopped or is unreachable."""


# ---------------------------------------------------------------- processes


def initialize(num_processes: int, process_id: int, coordinator: str,
               heartbeat_timeout_s: int = HEARTBEAT_TIMEOUT_S,
               init_timeout_s: int = INIT_TIMEOUT_S) -> None:
    """Join a run of `num_processes` processes (this one is `process_id`, 0 coordinates at
    `coordinator` = "HOST:PORT"). Call it before any training: importing `train` already
    started JAX's backends (module constants), so they are cleared and restarted inside the
    distributed runtime; uncommitted arrays such as those constants carry over. CPU
    collectives go through gloo; GPUs use NCCL without any setting here."""
    for name, value in (("num_processes", num_processes), ("process_id", process_id)):
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"{name} must be an int, got {value!r}")
    if num_processes < 1:
        raise ValueError(f"num_processes must be >= 1, got {num_processes}")
    if not 0 <= process_id < num_processes:
        raise ValueError(f"process_id must be in [0, {num_processes - 1}], got {process_id}")
    if not isinstance(coordinator, str) or not re.fullmatch(r"[^\s:]+:\d{1,5}", coordinator):
        raise ValueError(f"coordinator must be HOST:PORT (e.g. 127.0.0.1:12345), got "
                         f"{coordinator!r}")
    if int(coordinator.rsplit(":", 1)[1]) > 65535:
        raise ValueError(f"coordinator {coordinator!r}: port must be <= 65535")
    for name, value in (("heartbeat_timeout_s", heartbeat_timeout_s),
                        ("init_timeout_s", init_timeout_s)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    clear_backends()
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator, num_processes, process_id,
                               initialization_timeout=init_timeout_s,
                               heartbeat_timeout_seconds=heartbeat_timeout_s)


def use_cpu_devices(count: int) -> None:
    """Split this host's CPU into `count` XLA devices (what `--devices N` means on a machine
    without accelerators); restarts JAX's backends, so call it before any training."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"count must be an int >= 1, got {count!r}")
    clear_backends()
    jax.config.update("jax_num_cpu_devices", count)


def is_main_process() -> bool:
    """Whether this process writes logs, tables and checkpoints (process 0 of the run)."""
    return jax.process_index() == 0


# ---------------------------------------------------------------- the mesh


def world_mesh(devices: int | Sequence[jax.Device] | Mesh | None = None) -> Mesh:
    """A one-axis mesh named `worlds`: over `devices` devices (an int: the first
    devices/process_count of every process), the given devices, or all devices (None)."""
    if isinstance(devices, Mesh):
        if devices.axis_names != (WORLD_AXIS,):
            raise ValueError(f"a training mesh has the one axis {WORLD_AXIS!r}, got axes "
                             f"{devices.axis_names}")
        return devices
    if devices is None:
        return Mesh(np.asarray(jax.devices()), (WORLD_AXIS,))
    if isinstance(devices, bool) or not isinstance(devices, int):
        chosen = list(devices)
        if not chosen or not all(isinstance(d, jax.Device) for d in chosen):
            raise TypeError(f"devices must be an int, jax devices or a Mesh, got {devices!r}")
        return Mesh(np.asarray(chosen), (WORLD_AXIS,))
    procs = jax.process_count()
    available = len(jax.devices())
    if devices < 1 or devices % procs or devices > available:
        hint = (" (on CPU, XLA_FLAGS=--xla_force_host_platform_device_count=N before JAX "
                "starts gives N devices)" if jax.default_backend() == "cpu" else "")
        raise ValueError(f"devices={devices}: this run has {available} "
                         f"{jax.default_backend()} device(s) over {procs} process(es); ask for "
                         f"1 to {available}, a multiple of {procs}{hint}")
    per = devices // procs
    chosen = [d for p in range(procs)
              for d in sorted((d for d in jax.devices() if d.process_index == p),
                              key=lambda d: d.id)[:per]]
    return Mesh(np.asarray(chosen), (WORLD_AXIS,))


@contextlib.contextmanager
def training_mesh(mesh: Mesh | None) -> Iterator[Mesh | None]:
    """Within the block, `run_training` calls given no mesh use `mesh` (for a command that
    runs an experiment's rows without threading a mesh through each runner)."""
    token = _MESH.set(None if mesh is None else world_mesh(mesh))
    try:
        yield _MESH.get()
    finally:
        _MESH.reset(token)


def current_mesh() -> Mesh | None:
    """The mesh of the innermost `training_mesh` block, or None."""
    return _MESH.get()


def needs_mesh() -> bool:
    """Whether training must go through a mesh even when none was asked for (a
    multi-process run: the processes step their worlds together)."""
    return jax.process_count() > 1


# ---------------------------------------------------------------- a trainer on a mesh


def _is_key(x: Any) -> bool:
    dtype = getattr(x, "dtype", None)
    return dtype is not None and jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key)


def _key_data(tree: Any) -> Any:
    """`tree` with its typed keys as their raw key data (plain arrays)."""
    return jax.tree.map(lambda x: jax.random.key_data(x) if _is_key(x) else x, tree)


def state_shardings(abstract: Any, mesh: Mesh, axis: int = 0) -> Any:
    """Shardings shaped like the state `abstract`: leaves of its `world_fields` split on
    axis `axis` (the world batch; 1 where a leading axis of seeds comes first) over the
    mesh, every other leaf replicated."""
    fields = getattr(type(abstract), "world_fields", None)
    if fields is None:
        raise TypeError(f"{type(abstract).__name__} names no world_fields, so which of its "
                        "leaves hold the world batch is unknown")
    n = mesh.shape[WORLD_AXIS]
    replicated = NamedSharding(mesh, PartitionSpec())
    split = NamedSharding(mesh, PartitionSpec(*(None,) * axis, WORLD_AXIS))
    out = jax.tree.map(lambda _: replicated, abstract)
    changes = {}
    for name in fields:
        part = getattr(abstract, name)
        for path, leaf in jax.tree_util.tree_flatten_with_path(part)[0]:
            if len(leaf.shape) <= axis or leaf.shape[axis] % n:
                where = name + jax.tree_util.keystr(path)
                raise ValueError(
                    f"the world batch ({where}: shape {tuple(leaf.shape)}) must split evenly "
                    f"over the {n} devices of the mesh: make the number of worlds a multiple "
                    f"of {n}")
        changes[name] = jax.tree.map(lambda _: split, part)
    return dataclasses.replace(out, **changes)


class MeshTrainer:
    """`trainer` (the `run_training` interface: `init`, `update`, `config`, `num_updates`,
    `guard_names`) with its state laid out on `mesh`: same results, worlds split over the
    devices. `init` and `update` are jitted with the state's shardings; `key` is one the run
    will start from (its shape: one key, or a stack of seeds' keys). The world batch is axis
    `trainer.world_axis` of the `world_fields` leaves if the trainer says, else the first axis
    after those the run's `update_step` counter has (a wrapper's seed axis, say)."""

    def __init__(self, trainer: Any, mesh: Mesh, key: jax.Array | None = None) -> None:
        self.trainer = trainer
        self.mesh = world_mesh(mesh)
        self.config = trainer.config
        self.num_updates = trainer.num_updates
        self.metric_prefix = getattr(trainer, "metric_prefix", None)
        abstract = jax.eval_shape(trainer.init, jax.random.key(0) if key is None else key)
        axis = getattr(trainer, "world_axis", None)
        if axis is None:
            axis = len(getattr(getattr(abstract, "update_step", None), "shape", ()))
        self.shardings = state_shardings(abstract, self.mesh, int(axis))
        replicated = NamedSharding(self.mesh, PartitionSpec())
        self._init = jax.jit(trainer.init, out_shardings=self.shardings)
        self._update = jax.jit(trainer.update, in_shardings=(self.shardings,),
                               out_shardings=(self.shardings, replicated))
        self._replicate = jax.jit(_key_data, in_shardings=(self.shardings,),
                                  out_shardings=replicated)

    def init(self, key: jax.Array) -> Any:
        return collective(self._init, key)

    def update(self, state: Any) -> tuple[Any, dict]:
        """One chunk of updates; the metrics come back to the host (numpy)."""
        state, metrics = collective(self._update, state)
        return state, collective(jax.device_get, metrics)

    def guard_names(self, state: Any) -> list[str]:
        return self.trainer.guard_names(state)

    def gather(self, state: Any) -> Any:
        """The whole state on this host's default device, in every process (a collective:
        one all-gather program for the whole state)."""
        copies = collective(self._replicate, state)
        device = jax.local_devices()[0]

        def back(x, like):
            x = jax.device_put(np.asarray(x.addressable_data(0)), device)
            return jax.random.wrap_key_data(x, impl=jax.random.key_impl(like)) if _is_key(
                like) else x

        return jax.tree.map(back, copies, state)

    def place(self, state: Any) -> Any:
        """A host state (the same in every process, e.g. read from a checkpoint) on the mesh."""
        def put(x, sharding):
            if _is_key(x):
                impl = jax.random.key_impl(x)
                data = put(jax.random.key_data(x), sharding)
                return jax.jit(lambda d: jax.random.wrap_key_data(d, impl=impl),
                               out_shardings=sharding)(data)
            host = np.asarray(x)
            return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])

        return jax.tree.map(put, state, self.shardings)


def collective(fn: Callable, *args: Any, **kwargs: Any) -> Any:
    """`fn(*args, **kwargs)`; in a multi-process run, a failure (a collective that lost its
    peer) becomes a `ProcessLostError` that says so."""
    if jax.process_count() == 1:
        return fn(*args, **kwargs)
    try:
        return fn(*args, **kwargs)
    except Exception as err:  # noqa: BLE001 - the runtime raises several types for this
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ProcessLostError(
            f"process {jax.process_index()} of {jax.process_count()}: a collective of the "
            f"run failed, so another process has probably stopped ({first[:300]}); training "
            "stopped here, rerun every process with resume to continue from the last "
            "checkpoint") from err


def agree_on_step(step: int) -> None:
    """Check that every process resumes from the same update (a checkpoint folder that is not
    shared between hosts would make them diverge)."""
    if jax.process_count() == 1:
        return
    steps = np.asarray(collective(multihost_utils.process_allgather,
                                  np.asarray([step], np.int64)))
    steps = [int(s) for s in steps.reshape(-1)]
    if len(set(steps)) > 1:
        raise ValueError(f"the processes would resume from different updates {steps} (by "
                         "process): every process must read the same checkpoint (a folder "
                         "shared by all hosts)")


__all__ = ["HEARTBEAT_TIMEOUT_S", "INIT_TIMEOUT_S", "WORLD_AXIS", "MeshTrainer",
           "ProcessLostError", "agree_on_step", "collective", "current_mesh", "initialize",
           "is_main_process", "needs_mesh", "state_shardings", "training_mesh", "use_cpu_devices",
           "world_mesh"]

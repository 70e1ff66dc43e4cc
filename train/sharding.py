"""Shard the world batch across devices with `jax.sharding` (GSPMD through jit, no pmap).

The environment part of a `TrainerState` (every leaf has the env batch as its leading axis) is
split along a one-dimensional device mesh; parameters, optimiser state, buffer and counters are
replicated. XLA partitions the vmapped environment step and inserts the collectives the updates
need, so the numbers match one device up to float reassociation.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from train.algos.trainer import Trainer, TrainerState

ENV_AXIS = "envs"


def env_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A one-axis mesh named `envs` over the given devices (default: all of them)."""
    devices = list(jax.devices() if devices is None else devices)
    return Mesh(np.asarray(devices), (ENV_AXIS,))


def state_shardings(trainer: Trainer, mesh: Mesh) -> TrainerState:
    """TrainerState-shaped shardings: env leaves split on axis 0, the rest replicated."""
    n_dev = mesh.shape[ENV_AXIS]
    n_envs = trainer.config.num_envs
    if n_envs % n_dev:
        raise ValueError(
            f"config.num_envs={n_envs} must be divisible by the {n_dev} devices of the mesh"
        )
    abstract = jax.eval_shape(trainer.init, jax.random.key(0))
    replicated = NamedSharding(mesh, PartitionSpec())
    split = NamedSharding(mesh, PartitionSpec(ENV_AXIS))
    shardings = jax.tree.map(lambda _: replicated, abstract)
    return shardings.replace(env=jax.tree.map(lambda _: split, abstract.env))


def sharded_update(trainer: Trainer, mesh: Mesh) -> Callable[[TrainerState], tuple[Any, dict]]:
    """`trainer.update` jitted so the env batch stays split across the mesh between calls."""
    shardings = state_shardings(trainer, mesh)
    replicated = NamedSharding(mesh, PartitionSpec())
    return jax.jit(trainer.update, in_shardings=(shardings,), out_shardings=(shardings, replicated))


def sharded_init(trainer: Trainer, mesh: Mesh) -> Callable[[jax.Array], TrainerState]:
    """`trainer.init` jitted to produce a state already laid out on the mesh."""
    return jax.jit(trainer.init, out_shardings=state_shardings(trainer, mesh))

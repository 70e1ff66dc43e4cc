"""Node statuses: small integers so a batch of them is one int8 array."""

from __future__ import annotations

import enum

import jax.numpy as jnp


class Status(enum.IntEnum):
    """What a node returned this tick; INVALID means it was not ticked."""

    INVALID = 0
    SUCCESS = 1
    FAILURE = 2
    RUNNING = 3


INVALID = Status.INVALID
SUCCESS = Status.SUCCESS
FAILURE = Status.FAILURE
RUNNING = Status.RUNNING

STATUS_DTYPE = jnp.int8


def status_name(value: int) -> str:
    """The name of a status value (a Python or array integer), e.g. 'RUNNING'."""
    return Status(int(value)).name

"""Reward functions of learning nodes: `reward(obs, next_obs, node) -> f32`, applied after a tick.

`obs` is the observation dict the tree was ticked on, `next_obs` the one after the simulator
step, and `node` a `NodeTrace`: what that learning node did this tick (for a whole-tree
evaluation, what the root did). All are unbatched; training vmaps them over worlds.

A node may also declare a terminal function of the same arguments (bool): its episode ends,
without bootstrapping, where it is true (`ends_on_success`). The thesis's rewards (Tables 2 and
9) are `train.thesis.rewards`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxbt.status import FAILURE, RUNNING, SUCCESS


class NodeTrace(NamedTuple):
    """One node's part of a tick: ticked, the status it returned (INVALID if not ticked), the
    action it chose (0 for a node that is not a learning node) and the whole tree's trace."""

    ticked: jax.Array
    status: jax.Array
    action: jax.Array
    trace: Any


Obs = Mapping[str, jax.Array]
RewardFn = Callable[[Obs, Obs, NodeTrace], jax.Array]
TerminalFn = Callable[[Obs, Obs, NodeTrace], jax.Array]


@dataclass(frozen=True)
class StatusReward:
    """A reward from the status the node returned this tick (for a learning control-flow node,
    its chosen child's), one value per status (0 while not ticked). Pair it with
    `ends_on_success` as the node's terminal function (Table 9 is
    `train.thesis.rewards.status_reward`)."""

    success: float
    running: float
    failure: float

    def __call__(self, obs: Obs, next_obs: Obs, node: NodeTrace) -> jax.Array:
        del obs, next_obs
        s = node.status
        r = jnp.where(s == SUCCESS, self.success,
                      jnp.where(s == RUNNING, self.running,
                                jnp.where(s == FAILURE, self.failure, 0.0)))
        return r.astype(jnp.float32)


def ends_on_success(obs: Obs, next_obs: Obs, node: NodeTrace) -> jax.Array:
    """Terminal function: the node's episode ends when it returned SUCCESS (Table 9)."""
    del obs, next_obs
    return jnp.asarray(node.status == SUCCESS)


def step_penalty(value: float = -1.0) -> RewardFn:
    """A constant reward per tick (handy for counting ticks or as a baseline)."""

    def reward(obs: Obs, next_obs: Obs, node: NodeTrace) -> jax.Array:
        del obs, next_obs, node
        return jnp.asarray(value, jnp.float32)

    return reward


__all__ = [
    "NodeTrace", "Obs", "RewardFn", "StatusReward", "TerminalFn", "ends_on_success",
    "step_penalty",
]

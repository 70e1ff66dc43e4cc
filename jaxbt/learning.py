"""Learning nodes' spaces, observation flattening and the default (uniform random) policy.

A policy is `policy(params, obs_vec, mask, key) -> (action, extras)`: obs_vec is the flat float32
observation, mask a bool vector (one entry per action; for MultiDiscrete the groups' masks
concatenated), action an int32 scalar (Discrete) or int32[n_groups] (MultiDiscrete). The policy
must never pick a masked action.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium.spaces as spaces
import jax
import jax.numpy as jnp
import numpy as np

from jaxbt.errors import LearningNodeError
from jaxbt.nodes import Condition, Feature, LearningAction, LearningControl, LearningNode

Policy = Callable[[Any, jax.Array, jax.Array, jax.Array], tuple[jax.Array, Any]]


def _feature_space(node: LearningNode, i: int) -> spaces.Space:
    f = node.observation[i]
    if isinstance(f, Condition):
        return spaces.Discrete(2)
    if isinstance(f.space, (spaces.Discrete, spaces.Box)):
        return f.space
    raise LearningNodeError(
        node.name, f"feature {f.name!r}: space must be gymnasium Discrete or Box, "
        f"got {type(f.space).__name__}")


def _box_scaling(space: spaces.Box) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per element: whether it is scaled, its low and its range (1 where unscaled)."""
    low = np.asarray(space.low, np.float64).ravel()
    high = np.asarray(space.high, np.float64).ravel()
    scaled = np.isfinite(low) & np.isfinite(high) & (high > low)
    return scaled, np.where(scaled, low, 0.0), np.where(scaled, high - low, 1.0)


def feature_spaces(node: LearningNode) -> tuple[spaces.Space, ...]:
    """The gymnasium space of each observation feature, in order (Condition -> Discrete(2))."""
    return tuple(_feature_space(node, i) for i in range(len(node.observation)))


def observation_size(node: LearningNode) -> int:
    """Length of the flat observation vector the policy sees."""
    return int(observation_space(node).shape[0])


def observation_space(node: LearningNode) -> spaces.Box:
    """The space of the flat observation vector: one-hot blocks for discrete features, Box
    features scaled to [-1, 1] where their bounds are finite (passed through otherwise)."""
    lows: list[np.ndarray] = []
    highs: list[np.ndarray] = []
    for space in feature_spaces(node):
        if isinstance(space, spaces.Discrete):
            lows.append(np.zeros(int(space.n)))
            highs.append(np.ones(int(space.n)))
        else:
            scaled, _, _ = _box_scaling(space)
            lows.append(np.where(scaled, -1.0, np.asarray(space.low, np.float64).ravel()))
            highs.append(np.where(scaled, 1.0, np.asarray(space.high, np.float64).ravel()))
    low = np.concatenate(lows) if lows else np.zeros(0)
    high = np.concatenate(highs) if highs else np.zeros(0)
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


def action_nvec(node: LearningNode) -> tuple[int, ...]:
    """Number of choices per group (one group unless MultiDiscrete)."""
    if isinstance(node, LearningAction):
        return tuple(len(g) for g in node.groups)
    if isinstance(node, LearningControl):
        return (len(node.children),)
    raise TypeError(f"not a learning node: {type(node).__name__}")


def is_multi(node: LearningNode) -> bool:
    """Whether the node's action space is MultiDiscrete."""
    return isinstance(node, LearningAction) and node.multi


def action_space(node: LearningNode) -> spaces.Space:
    """Discrete(n) for a LearningControl or a flat LearningAction, else MultiDiscrete."""
    nvec = action_nvec(node)
    return spaces.MultiDiscrete(list(nvec)) if is_multi(node) else spaces.Discrete(nvec[0])


def flatten_observation(node: LearningNode, values: Sequence[Any]) -> jax.Array:
    """The flat float32 vector for the raw feature values (one per observation feature)."""
    parts = []
    for space, value in zip(feature_spaces(node), values, strict=True):
        if isinstance(space, spaces.Discrete):
            index = jnp.asarray(value).astype(jnp.int32) - int(space.start)
            parts.append(jax.nn.one_hot(index, int(space.n), dtype=jnp.float32))
        else:
            scaled, low, span = _box_scaling(space)
            x = jnp.ravel(jnp.asarray(value, jnp.float32))
            y = 2.0 * (x - low.astype(np.float32)) / span.astype(np.float32) - 1.0
            parts.append(jnp.where(scaled, y, x) if not scaled.all() else y)
    return jnp.concatenate(parts) if parts else jnp.zeros((0,), jnp.float32)


def observe_node(node: LearningNode, obs: Any, bb: Any) -> tuple[jax.Array, jax.Array]:
    """What a learning node sees at `obs` with blackboard view `bb`: its flat float32
    observation vector and its flat action mask (bool (sum(nvec),))."""
    obs_vec = flatten_observation(node, [f.fn(obs, bb) for f in node.observation])
    if node.masks is None:
        masks: tuple = (None,) * sum(action_nvec(node))
    elif is_multi(node):
        masks = tuple(m for group in node.masks for m in group)
    else:
        masks = tuple(node.masks)
    mask = jnp.stack([jnp.asarray(True) if m is None else jnp.asarray(m.fn(obs, bb), bool)
                      for m in masks])
    return obs_vec, mask


def can_act(mask: jax.Array, nvec: Sequence[int]) -> jax.Array:
    """Every sub-action has an allowed choice in `mask` (else the node fails without choosing)."""
    offsets = np.cumsum((0,) + tuple(nvec))
    ok = jnp.asarray(True)
    for g in range(len(nvec)):
        ok = ok & mask[..., offsets[g]:offsets[g + 1]].any(axis=-1)
    return ok


def feature_value(feature: Condition | Feature, obs: Any, bb: Any) -> Any:
    """The raw value of one observation feature."""
    return feature.fn(obs, bb)


def uniform_policy(nvec: Sequence[int], multi: bool) -> Policy:
    """A policy choosing uniformly among the unmasked actions (per group if multi)."""
    nvec = tuple(int(n) for n in nvec)
    offsets = np.cumsum((0,) + nvec)

    def pick(mask: jax.Array, key: jax.Array) -> jax.Array:
        logits = jnp.where(mask, 0.0, -jnp.inf)
        return jax.random.categorical(key, logits).astype(jnp.int32)

    def policy(params: Any, obs: jax.Array, mask: jax.Array, key: jax.Array):
        del params, obs
        if not multi:
            return pick(mask, key), {}
        keys = jax.random.split(key, len(nvec))
        actions = [pick(mask[offsets[g]:offsets[g + 1]], keys[g]) for g in range(len(nvec))]
        return jnp.stack(actions), {}

    return policy


def default_policy(node: LearningNode) -> Policy:
    """The uniform random policy over the node's action space."""
    return uniform_policy(action_nvec(node), is_multi(node))

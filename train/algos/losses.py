"""Pure loss pieces for PPO and DQN (no networks here; the algorithms apply theirs)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def huber(x: jax.Array, delta: float = 1.0) -> jax.Array:
    """Elementwise Huber: x^2/2 inside |x| <= delta, delta * (|x| - delta/2) outside."""
    a = jnp.abs(x)
    return jnp.where(a <= delta, 0.5 * x * x, delta * (a - 0.5 * delta))


def weighted_mean(x: jax.Array, weights: jax.Array | None = None) -> jax.Array:
    """Mean of x, or its weights-weighted mean (weights 0 drop an element; all 0 gives 0)."""
    if weights is None:
        return x.mean()
    return jnp.sum(x * weights) / jnp.maximum(jnp.sum(weights), 1e-8)


def normalize(x: jax.Array, weights: jax.Array | None = None, eps: float = 1e-8) -> jax.Array:
    """(x - mean) / (std + eps), as PPO2 does for each minibatch's advantages."""
    mean = weighted_mean(x, weights)
    std = jnp.sqrt(weighted_mean((x - mean) ** 2, weights))
    return (x - mean) / (std + eps)


def clipped_policy_loss(
    log_prob: jax.Array,
    old_log_prob: jax.Array,
    advantages: jax.Array,
    clip: float,
    weights: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """PPO's clipped surrogate, to minimise: mean(max(-r A, -clip(r, 1-e, 1+e) A)).

    `weights` (same shape, e.g. 0 where a learning node was not ticked) weight the mean.
    Also returns the approximate KL (mean of (r - 1) - log r) and the fraction of clipped ratios.
    """
    log_ratio = log_prob - old_log_prob
    ratio = jnp.exp(log_ratio)
    unclipped = -advantages * ratio
    clipped = -advantages * jnp.clip(ratio, 1.0 - clip, 1.0 + clip)
    loss = weighted_mean(jnp.maximum(unclipped, clipped), weights)
    approx_kl = weighted_mean((ratio - 1.0) - log_ratio, weights)
    clip_frac = weighted_mean((jnp.abs(ratio - 1.0) > clip).astype(jnp.float32), weights)
    return loss, approx_kl, clip_frac


def value_loss(
    values: jax.Array,
    old_values: jax.Array,
    returns: jax.Array,
    clip: float | None,
    weights: jax.Array | None = None,
) -> jax.Array:
    """0.5 * mean squared error to the returns; with `clip`, PPO2's pessimistic clipped version
    0.5 * mean(max((v - R)^2, (v_old + clip(v - v_old, -c, c) - R)^2))."""
    err = (values - returns) ** 2
    if clip is None:
        return 0.5 * weighted_mean(err, weights)
    clipped = old_values + jnp.clip(values - old_values, -clip, clip)
    return 0.5 * weighted_mean(jnp.maximum(err, (clipped - returns) ** 2), weights)


def q_learning_target(
    reward: jax.Array,
    terminated: jax.Array,
    next_q_target: jax.Array,
    next_q_online: jax.Array | None,
    gamma: float | jax.Array,
) -> jax.Array:
    """r + gamma * (1 - terminated) * Q_target(s', a*), per sub-action (last axis); `gamma` may
    be per sample (a semi-MDP transition of k ticks bootstraps with gamma^k).

    Double Q-learning picks a* with the online network (`next_q_online`); plain DQN (None) takes
    the target network's max. Q arrays are (..., n_actions) for one sub-action.
    """
    if next_q_online is None:
        best = next_q_target.max(axis=-1)
    else:
        a_star = jnp.argmax(next_q_online, axis=-1)
        best = jnp.take_along_axis(next_q_target, a_star[..., None], axis=-1)[..., 0]
    return reward + gamma * (1.0 - terminated.astype(jnp.float32)) * best

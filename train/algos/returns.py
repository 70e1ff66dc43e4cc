"""Truncation-aware generalised advantage estimation over time-major rollouts."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    terminated: jax.Array,
    truncated: jax.Array,
    gamma: float,
    lam: float,
) -> tuple[jax.Array, jax.Array]:
    """Advantages and value targets; arrays are time-major (T, ...).

    `next_values[t]` is V of the observation step t led to (the final observation when the
    episode ended there). A terminated step bootstraps nothing; a truncated step bootstraps
    from `next_values[t]`; either way the advantage does not flow across the episode boundary:
        delta_t = r_t + gamma * (1 - term_t) * V(s'_t) - V(s_t)
        A_t     = delta_t + gamma * lam * (1 - (term_t | trunc_t)) * A_{t+1}
    """
    not_term = 1.0 - terminated.astype(jnp.float32)
    not_done = 1.0 - (terminated | truncated).astype(jnp.float32)
    deltas = rewards + gamma * not_term * next_values - values

    def backward(carry, x):
        delta, keep = x
        adv = delta + gamma * lam * keep * carry
        return adv, adv

    _, adv = jax.lax.scan(
        backward, jnp.zeros_like(values[0]), (deltas, not_done), reverse=True
    )
    return adv, adv + values

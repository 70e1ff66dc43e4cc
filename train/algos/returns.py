"""Returns over time-major rollouts: truncation-aware GAE (PPO) and n-step transitions (DQN)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from train.core import Transition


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


def n_step_transitions(tr: Transition, valid: jax.Array | None, gamma: float, n: int
                       ) -> Transition:
    """Time-major (T, ...) one-step transitions folded into n-step ones (Rainbow's multi-step
    targets): transition t takes the rewards of up to n consecutive steps, discounted, and
    bootstraps from the last one's next observation with the product of their discounts.

    A step is folded in only while the episode goes on (no step before it terminated or was
    truncated) and it is `valid` (None: every step); the rollout chunk's end cuts the lookahead,
    so its last steps keep fewer. The result carries `discount` (gamma^k, or the product of the
    transitions' own discounts where they have one, as options do).
    """
    if n < 1:
        raise ValueError(f"n-step returns need n >= 1, got {n}")
    t_len = tr.reward.shape[0]
    disc = (jnp.full(tr.reward.shape, gamma, jnp.float32) if tr.discount is None
            else tr.discount.astype(jnp.float32))
    ok = jnp.ones(tr.reward.shape, bool) if valid is None else valid.astype(bool)
    done = tr.terminated | tr.truncated
    reward, discount = tr.reward.astype(jnp.float32), disc
    last = (tr.terminated, tr.truncated, tr.next_obs, tr.next_mask)
    alive = ~done

    def ahead(x: jax.Array, j: int, fill: jax.Array | bool) -> jax.Array:
        """x shifted j steps back in time: row t holds x[t + j], `fill` past the end."""
        pad = jnp.full((j,) + x.shape[1:], fill, x.dtype)
        return jnp.concatenate([x[j:], pad], axis=0)

    for j in range(1, min(n, t_len)):
        take = alive & ahead(ok, j, False)
        reward = reward + jnp.where(take, discount * ahead(tr.reward, j, 0), 0.0)
        discount = jnp.where(take, discount * ahead(disc, j, 1), discount)

        def pick(new: jax.Array, old: jax.Array, take=take) -> jax.Array:
            return jnp.where(take.reshape(take.shape + (1,) * (old.ndim - take.ndim)), new, old)

        last = tuple(pick(ahead(x, j, 0), x_old) for x, x_old in
                     zip((tr.terminated, tr.truncated, tr.next_obs, tr.next_mask), last))
        alive = take & ~ahead(done, j, True)
    terminated, truncated, next_obs, next_mask = last
    return tr.replace(reward=reward, terminated=terminated, truncated=truncated,
                      next_obs=next_obs, next_mask=next_mask, discount=discount)

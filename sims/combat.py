"""Damage rules shared by the agent and mobs: cool-down scaling, invulnerability, explosions."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sims.physics import length


def cooldown_scale(since_swing: jax.Array, cooldown: jax.Array) -> jax.Array:
    """MC 1.9+ attack strength 0.2 + 0.8 p^2, p = clip((ticks since swing + 0.5) / cool-down)."""
    p = jnp.clip((since_swing + 0.5) / cooldown, 0.0, 1.0)
    return 0.2 + 0.8 * p * p


def apply_damage(health, hurt_time, last_damage, amount, invulnerable_ticks):
    """Apply `amount` (>= 0) of damage under MC's invulnerability rule.

    While `hurt_time` > 0 only the part exceeding the hit that started it lands. Returns
    (health, hurt_time, last_damage, dealt) where `dealt` is the health actually removed.
    """
    hurt = hurt_time > 0
    effective = jnp.where(hurt, jnp.maximum(amount - last_damage, 0.0), amount)
    effective = jnp.where(amount > 0, effective, 0.0)
    new_health = jnp.maximum(health - effective, 0.0)
    dealt = health - new_health
    started = (~hurt) & (effective > 0)
    hurt_time = jnp.where(started, invulnerable_ticks, hurt_time)
    last_damage = jnp.where(started, amount, jnp.where(effective > 0, amount, last_damage))
    return new_health, hurt_time, last_damage, dealt


def explosion_damage(distance: jax.Array, power: jax.Array) -> jax.Array:
    """MC explosion damage to an entity at `distance` (full exposure): zero beyond 2 x power."""
    impact = jnp.clip(1.0 - distance / (2.0 * power), 0.0, 1.0)
    return jnp.where(impact > 0, (impact * impact + impact) / 2.0 * 7.0 * 2.0 * power + 1.0, 0.0)


def knockback_velocity(
    vel: jax.Array, direction_xz: jax.Array, strength: jax.Array, on_ground: jax.Array
) -> jax.Array:
    """MC knock-back: halve the velocity, push away horizontally, and lift when on the ground."""
    n = direction_xz / jnp.maximum(length(direction_xz), 1e-6)
    vx = vel[0] / 2 + n[0] * strength
    vz = vel[2] / 2 + n[1] * strength
    vy = jnp.where(on_ground & (strength > 0), jnp.minimum(0.4, vel[1] / 2 + strength), vel[1])
    return jnp.stack([vx, vy, vz])

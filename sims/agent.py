"""The agent's controls (persisting settings, turning, aiming) and its walking/jumping motion."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sims import constants as const
from sims.commands import KEEP, Command
from sims.physics import (
    heading,
    length,
    move_box,
    vertical_motion,
    wrap_degrees,
    yaw_pitch_towards,
)
from sims.state import Agent, Params


def eye(agent: Agent) -> jax.Array:
    """The agent's eye position."""
    return agent.pos + jnp.asarray([0.0, const.AGENT_EYE, 0.0])


def apply_settings(agent: Agent, command: Command) -> Agent:
    """Persisting Malmö settings and item selection: KEEP / -1 leave them unchanged."""

    def setting(old, new, lo):
        return jnp.where(new == KEEP, old, jnp.clip(new, lo, 1)).astype(jnp.int32)

    sel = command["select"]
    selected = jnp.where((sel >= 0) & (sel < const.N_ITEMS), sel, agent.selected).astype(jnp.int32)
    return agent.replace(
        forward=setting(agent.forward, command["forward"], -1),
        strafe=setting(agent.strafe, command["strafe"], -1),
        attacking=setting(agent.attacking, command["attack"], 0),
        selected=selected,
    )


def apply_turning(
    agent: Agent,
    command: Command,
    params: Params,
    enemy_point: jax.Array,
    enemy_alive: jax.Array,
    target_point: jax.Array,
) -> Agent:
    """Bounded turn/pitch, bounded turn toward the enemy, and instant look-at enemy/target."""
    lim = params.turn_limit
    yaw = agent.yaw + jnp.clip(command["turn"], -lim, lim)
    pitch = agent.pitch + jnp.clip(command["pitch"], -lim, lim)
    e_yaw, e_pitch = yaw_pitch_towards(eye(agent), enemy_point)
    t_yaw, t_pitch = yaw_pitch_towards(eye(agent), target_point)
    towards = command["turn_to_enemy"] & enemy_alive
    yaw = jnp.where(towards, yaw + jnp.clip(wrap_degrees(e_yaw - yaw), -lim, lim), yaw)
    pitch = jnp.where(towards, pitch + jnp.clip(e_pitch - pitch, -lim, lim), pitch)
    look = command["look_at_enemy"] & enemy_alive
    yaw = jnp.where(look, e_yaw, yaw)
    pitch = jnp.where(look, e_pitch, pitch)
    yaw = jnp.where(command["look_at_target"], t_yaw, yaw)
    pitch = jnp.where(command["look_at_target"], t_pitch, pitch)
    return agent.replace(
        yaw=wrap_degrees(yaw), pitch=jnp.clip(pitch, -const.PITCH_LIMIT, const.PITCH_LIMIT)
    )


def walk(columns: jax.Array, agent: Agent, command: Command, params: Params) -> Agent:
    """One tick of motion: the settings' walk (slow when asked), knock-back, jump, gravity,
    colliding with the solid cells of the world's column masks (`World.columns`)."""
    fwd, right = heading(agent.yaw)
    wish = agent.forward.astype(jnp.float32) * fwd + agent.strafe.astype(jnp.float32) * right
    wish = wish / jnp.maximum(length(wish), 1.0)
    speed = jnp.where(command["slow"], params.sneak_speed, params.walk_speed)
    vy = jnp.where(command["jump"] & agent.on_ground, params.jump_velocity, agent.vel[1])
    vy = jnp.where(vy == 0, -1e-3, vy)  # a resting body probes the ground below it
    delta = jnp.stack([wish[0] * speed + agent.vel[0], vy, wish[1] * speed + agent.vel[2]])
    pos, hit = move_box(columns, agent.pos, delta, const.AGENT_HALF_WIDTH, const.AGENT_HEIGHT)
    landed = hit[1] & (delta[1] < 0)
    vy = jnp.where(hit[1], 0.0, vy)
    friction = jnp.where(landed, const.GROUND_FRICTION, 0.91)
    vel = jnp.stack(
        [
            jnp.where(hit[0], 0.0, agent.vel[0] * friction),
            vertical_motion(vy, params.gravity),
            jnp.where(hit[2], 0.0, agent.vel[2] * friction),
        ]
    )
    return agent.replace(pos=pos, vel=vel, on_ground=landed)

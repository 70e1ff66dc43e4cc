"""Arrows: spawned by skeletons, fly ballistically, hit the agent's box or stop at blocks."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sims import constants as const
from sims.fusion import fence
from sims.grid import solid_in_columns
from sims.physics import length
from sims.ray import segment_box
from sims.state import Arrows, Params

_SAMPLES = jnp.asarray([0.25, 0.5, 0.75, 1.0], jnp.float32)  # block checks along one tick's flight


def arrows_in_flight(shoot_interval: int) -> int:
    """Most arrows one skeleton can have in flight at once: it shoots every interval + 1 ticks
    (`mobs.act` re-arms its cool-down to the interval), and an arrow lives ARROW_LIFETIME - 1
    ticks after the one it was shot in. A pool this large per mob never loses a shot."""
    return (const.ARROW_LIFETIME - 1) // (shoot_interval + 1) + 1


def spawn(
    arrows: Arrows,
    do: jax.Array,
    start: jax.Array,
    aim: jax.Array,
    noise: jax.Array,
    params: Params,
) -> Arrows:
    """Put one arrow in the first free slot where `do`; aim is perturbed by MC's gaussian spread."""
    do = fence(do)  # once per world: else the mobs' chain behind it re-runs per slot and axis
    direction = aim / jnp.maximum(length(aim), 1e-6)
    direction = direction + noise * const.ARROW_SPREAD * params.arrow_inaccuracy
    vel = direction * params.arrow_speed
    free = ~arrows.alive
    slot = jnp.argmax(free)
    put = do & free[slot] & (jnp.arange(free.shape[0]) == slot)
    return Arrows(
        alive=arrows.alive | put,
        pos=jnp.where(put[:, None], start, arrows.pos),
        vel=jnp.where(put[:, None], vel, arrows.vel),
        age=jnp.where(put, 0, arrows.age),
    )


def fly(
    columns: jax.Array,
    height: int,
    arrows: Arrows,
    agent_lo: jax.Array,
    agent_hi: jax.Array,
    params: Params,
) -> tuple[Arrows, jax.Array, jax.Array]:
    """Advance every arrow one tick against the world's solid columns (`height`: the grid's Y):
    (arrows, hit_agent (A,) bool, flight directions (A, 3))."""
    arrows = arrows.replace(pos=fence(arrows.pos), vel=fence(arrows.vel))  # spawned this tick
    f_agent = jax.vmap(segment_box, in_axes=(0, 0, None, None))(
        arrows.pos, arrows.vel, agent_lo, agent_hi
    )
    x, y, z = (
        jnp.floor(arrows.pos[:, a, None] + _SAMPLES[None, :] * arrows.vel[:, a, None]).astype(
            jnp.int32
        )
        for a in range(3)
    )  # (A, samples) cells of the points along the flight
    blocked = solid_in_columns(columns, height, x, y, z)
    f_block = jnp.min(jnp.where(blocked, _SAMPLES[None, :], jnp.inf), axis=1)
    hit_agent = arrows.alive & (f_agent <= f_block) & (f_agent <= 1.0)
    stopped = arrows.alive & jnp.isfinite(f_block)
    age = arrows.age + 1
    alive = arrows.alive & ~hit_agent & ~stopped & (age < const.ARROW_LIFETIME)
    vel = arrows.vel * const.ARROW_DRAG - jnp.asarray([0.0, const.ARROW_GRAVITY, 0.0])
    return Arrows(alive=alive, pos=arrows.pos + arrows.vel, vel=vel, age=age), hit_agent, arrows.vel

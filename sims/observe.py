"""`observe(world, params) -> dict`: everything the thesis's conditions and learning nodes read,
with the keys and dtypes of docs/interfaces.md."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sims import mobs as mobs_lib
from sims.agent import eye
from sims.grid import block_at, cell_of, is_solid
from sims.physics import heading, length, wrap_degrees, yaw_pitch_towards
from sims.state import Params, World
from sims.step import target_point

NO_ENEMY_DISTANCE = 100.0  # enemy_distance when there is no live enemy

_COMPASS = jnp.asarray(
    [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)], jnp.float32
)  # (forward, right) of N, NE, E, SE, S, SW, W, NW
_COMPASS_UNIT = _COMPASS / jnp.linalg.norm(_COMPASS, axis=-1, keepdims=True)
_NINE_BITS = jnp.left_shift(1, jnp.arange(9, dtype=jnp.int32))  # feet-layer cell (x, z) -> bit
_PROBE = 0.6  # blocks from the feet centre to the probed point: half the width plus 0.3


_WINDOW = jnp.stack(
    jnp.meshgrid(jnp.arange(3), jnp.arange(4), jnp.arange(3), indexing="ij"), -1
).astype(jnp.int32)  # (3, 4, 3, 3) cell offsets of the surroundings window from its corner


def surroundings(world: World) -> jax.Array:
    """(3, 4, 3) block ids around the agent's cell: x, z from -1 to +1, y from feet-1 to head+1.
    One gather of the 36 cells (3.5x cheaper than a sliced window re-shifted at the edges)."""
    base = cell_of(world.agent.pos + jnp.asarray([0.0, 1e-3, 0.0]))
    return block_at(world.grid, base - 1 + _WINDOW)


def blocked(world: World, around: jax.Array) -> jax.Array:
    """(8,) a solid block at foot height just past the agent's box toward each compass direction,
    read from the surroundings window (`around`, row 1 is the feet's layer) as a 9-bit mask."""
    fwd, right = heading(world.agent.yaw)
    dirs = _COMPASS_UNIT[:, :1] * fwd[None] + _COMPASS_UNIT[:, 1:] * right[None]
    p = world.agent.pos
    px = jnp.floor(p[0] + _PROBE * dirs[:, 0]).astype(jnp.int32) - jnp.floor(p[0]).astype(jnp.int32)
    pz = jnp.floor(p[2] + _PROBE * dirs[:, 1]).astype(jnp.int32) - jnp.floor(p[2]).astype(jnp.int32)
    feet = around[:, 1, :].reshape(-1)
    solid = is_solid(feet)
    mask = jnp.sum(jnp.where(solid, _NINE_BITS, 0))
    slot = jnp.clip((px + 1) * 3 + (pz + 1), 0, 8)  # probes move under one block: |px|, |pz| <= 1
    return ((mask >> slot) & 1) == 1


def _towards(world: World, point: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Distance from the eye, and signed yaw and pitch from the current view, to a point."""
    origin = eye(world.agent)
    yaw, pitch = yaw_pitch_towards(origin, point)
    return (
        length(point - origin),
        wrap_degrees(yaw - world.agent.yaw),
        pitch - world.agent.pitch,
    )


def observe(world: World, params: Params) -> dict[str, jax.Array]:
    """The observation dict of one world (vmap for a batch)."""
    agent, mobs = world.agent, world.mobs
    alive = mobs.alive[0]
    enemy = mobs_lib.centre(mobs)[0]
    e_dist, e_yaw, e_pitch = _towards(world, enemy)
    t_dist, t_yaw, t_pitch = _towards(world, target_point(world, params))
    e_dist = jnp.where(alive, e_dist, NO_ENEMY_DISTANCE)
    f32, i32 = jnp.float32, jnp.int32
    around = surroundings(world)
    return {
        "enemy_alive": alive,
        "enemy_close": alive & (e_dist <= params.observe_range),
        "enemy_distance": e_dist.astype(f32),
        "enemy_yaw": jnp.where(alive, e_yaw, 0.0).astype(f32),
        "enemy_pitch": jnp.where(alive, e_pitch, 0.0).astype(f32),
        "enemy_targeted": world.aim.enemy_targeted & alive,
        "enemy_type": mobs.kind[0].astype(i32),
        "enemy_health": jnp.where(alive, mobs.health[0], 0.0).astype(f32),
        "health": agent.health.astype(f32),
        "forward_state": agent.forward.astype(i32),
        "strafe_state": agent.strafe.astype(i32),
        "attack_state": agent.attacking.astype(i32),
        "blocked": blocked(world, around),
        "on_ground": agent.on_ground,
        "surroundings": around,
        "inventory": agent.inventory.astype(i32),
        "selected": agent.selected.astype(i32),
        "aimed_block": world.aim.block.astype(i32),
        "target_distance": t_dist.astype(f32),
        "target_yaw": t_yaw.astype(f32),
        "target_pitch": t_pitch.astype(f32),
        "damage_dealt": world.events.damage_dealt.astype(f32),
        "damage_taken": world.events.damage_taken.astype(f32),
        "enemy_killed": world.events.enemy_killed,
        "agent_died": world.events.agent_died,
        "mission_over": world.mission_over,
        "tick": world.tick.astype(i32),
    }


OBS_KEYS = (
    "enemy_alive",
    "enemy_close",
    "enemy_distance",
    "enemy_yaw",
    "enemy_pitch",
    "enemy_targeted",
    "enemy_type",
    "enemy_health",
    "health",
    "forward_state",
    "strafe_state",
    "attack_state",
    "blocked",
    "on_ground",
    "surroundings",
    "inventory",
    "selected",
    "aimed_block",
    "target_distance",
    "target_yaw",
    "target_pitch",
    "damage_dealt",
    "damage_taken",
    "enemy_killed",
    "agent_died",
    "mission_over",
    "tick",
)
"""Every key `observe` returns (docs/interfaces.md)."""

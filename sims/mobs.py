"""Mob behaviour: skeletons keep their distance and shoot, zombies walk up and hit, creepers walk
up, swell and explode. All mobs collide with blocks and hop one-block steps."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from sims import constants as const
from sims.combat import explosion_damage
from sims.grid import cell_of, solid_in_columns
from sims.lookup import take
from sims.physics import length, move_box, vertical_motion
from sims.state import Mobs, Params

MOB_HEIGHT = jnp.asarray(const.MOB_HEIGHT, jnp.float32)
MOB_EYE = jnp.asarray(const.MOB_EYE, jnp.float32)


@struct.dataclass
class MobAttacks:
    """What the mobs did to the agent this tick, per mob slot."""

    melee: jax.Array  # f32 (M,) melee damage landed by zombies
    explosion: jax.Array  # f32 (M,) explosion damage from creepers
    shoot: jax.Array  # bool (M,) a skeleton releases an arrow
    arrow_start: jax.Array  # f32 (M, 3)
    arrow_aim: jax.Array  # f32 (M, 3) unnormalised aim direction (before noise)


def centre(mobs: Mobs) -> jax.Array:
    """Centre of each mob's box (M, 3)."""
    h = take(MOB_HEIGHT, mobs.kind)
    return mobs.pos + jnp.stack([jnp.zeros_like(h), h / 2, jnp.zeros_like(h)], axis=-1)


def boxes(mobs: Mobs) -> tuple[jax.Array, jax.Array]:
    """Each mob's box corners (lo, hi), (M, 3) each."""
    h = take(MOB_HEIGHT, mobs.kind)
    w = jnp.full_like(h, const.MOB_HALF_WIDTH)
    lo = mobs.pos - jnp.stack([w, jnp.zeros_like(h), w], axis=-1)
    hi = mobs.pos + jnp.stack([w, h, w], axis=-1)
    return lo, hi


def act(
    columns: jax.Array,
    height: int,
    mobs: Mobs,
    agent_pos: jax.Array,
    tick: jax.Array,
    params: Params,
) -> tuple[Mobs, MobAttacks]:
    """One tick of every mob: choose a walk, move with collision (`columns`: the world's solid
    column masks, `height`: the grid's Y), attack the agent."""
    kind = mobs.kind
    to_agent = agent_pos[None, :] - mobs.pos
    dist_h = jnp.sqrt(to_agent[:, 0] ** 2 + to_agent[:, 2] ** 2)
    dist = length(to_agent, axis=-1)
    d = jnp.stack([to_agent[:, 0], to_agent[:, 2]], axis=-1) / jnp.maximum(dist_h, 1e-6)[:, None]
    perp = jnp.stack([-d[:, 1], d[:, 0]], axis=-1)

    is_skel = kind == const.MobType.SKELETON
    is_zombie = kind == const.MobType.ZOMBIE
    is_creeper = kind == const.MobType.CREEPER
    swelling = is_creeper & (
        (dist < params.creeper_ignite_range)
        | ((mobs.fuse > 0) & (dist < params.creeper_cancel_range))
    )
    skel_dir = jnp.where(
        dist_h > params.skeleton_far, 1.0, jnp.where(dist_h < params.skeleton_near, -1.0, 0.0)
    )
    strafe_sign = jnp.where((tick // 40) % 2 == 0, 1.0, -1.0)
    skel_move = skel_dir[:, None] * d + jnp.where(skel_dir == 0, strafe_sign, 0.0)[:, None] * perp
    chase = (dist_h > 0.9) & ~swelling
    chase_move = jnp.where(chase[:, None], d, 0.0)
    wish = jnp.where(is_skel[:, None], skel_move, chase_move)
    wish = wish / jnp.maximum(length(wish, axis=-1, keepdims=True), 1.0)
    wish = jnp.where(mobs.alive[:, None], wish, 0.0)
    speed = take(params.mob_speed, kind)

    ahead = mobs.pos + jnp.stack([wish[:, 0] * 0.6, jnp.full_like(dist, 0.5), wish[:, 1] * 0.6], -1)
    a = cell_of(ahead)  # solid there: read from the column masks, not the batch's 19 MB of grids
    blocked_ahead = solid_in_columns(columns, height, a[:, 0], a[:, 1], a[:, 2])
    step_up = blocked_ahead & mobs.on_ground & jnp.any(wish != 0, axis=-1)
    vy = jnp.where(step_up, params.jump_velocity, mobs.vel[:, 1])
    vy = jnp.where(vy == 0, -1e-3, vy)  # a resting body probes the ground below it
    delta = jnp.stack(
        [wish[:, 0] * speed + mobs.vel[:, 0], vy, wish[:, 1] * speed + mobs.vel[:, 2]], -1
    )
    delta = jnp.where(mobs.alive[:, None], delta, 0.0)
    move = jax.vmap(move_box, in_axes=(None, 0, 0, None, 0))
    pos, hit = move(columns, mobs.pos, delta, const.MOB_HALF_WIDTH, take(MOB_HEIGHT, kind))
    landed = hit[:, 1] & (delta[:, 1] < 0)
    vy = jnp.where(hit[:, 1], 0.0, vy)
    friction = jnp.where(landed, const.GROUND_FRICTION, 0.91)
    vel = jnp.stack(
        [
            jnp.where(hit[:, 0], 0.0, mobs.vel[:, 0] * friction),
            vertical_motion(vy, params.gravity),
            jnp.where(hit[:, 2], 0.0, mobs.vel[:, 2] * friction),
        ],
        -1,
    )
    vel = jnp.where(mobs.alive[:, None], vel, 0.0)

    ready = mobs.alive & (mobs.cooldown <= 0)
    melee_hit = ready & is_zombie & (dist < params.zombie_reach)
    shoot = ready & is_skel & (dist < params.skeleton_shoot_range)
    cooldown = jnp.where(
        melee_hit,
        params.zombie_attack_interval,
        jnp.where(shoot, params.skeleton_shoot_interval, mobs.cooldown - 1),
    )
    fuse = jnp.where(swelling & mobs.alive, mobs.fuse + 1, jnp.maximum(mobs.fuse - 1, 0))
    explode = mobs.alive & is_creeper & (fuse >= params.creeper_fuse)
    blast = jnp.where(explode, explosion_damage(dist, params.explosion_power), 0.0)

    start = mobs.pos + jnp.stack([0.5 * d[:, 0], take(MOB_EYE, kind), 0.5 * d[:, 1]], -1)
    target = agent_pos + jnp.asarray([0.0, const.AGENT_HEIGHT / 3, 0.0])
    aim = target[None, :] - start
    aim = aim.at[:, 1].add(0.2 * jnp.sqrt(aim[:, 0] ** 2 + aim[:, 2] ** 2))

    mobs = mobs.replace(
        pos=pos,
        vel=vel,
        on_ground=landed,
        cooldown=jnp.maximum(cooldown, -1).astype(jnp.int32),
        fuse=jnp.where(explode, 0, fuse).astype(jnp.int32),
        alive=mobs.alive & ~explode,
        hurt_time=jnp.maximum(mobs.hurt_time - 1, 0),
    )
    attacks = MobAttacks(
        melee=jnp.where(melee_hit, params.zombie_damage, 0.0),
        explosion=blast,
        shoot=shoot,
        arrow_start=start,
        arrow_aim=aim,
    )
    return mobs, attacks

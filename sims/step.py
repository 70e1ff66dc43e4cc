"""`step(world, command, params) -> world`: one simulator tick as a flat pipeline of subsystems.

Order within a tick: settings and turning -> eye ray -> melee / mining / placing / crafting ->
agent motion -> dropped items -> mobs -> arrows -> damage to the agent -> mission bookkeeping.
A world whose mission is over is frozen: `step` returns it unchanged (with empty events).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sims import arrows as arrows_lib
from sims import blocks
from sims import constants as const
from sims import mobs as mobs_lib
from sims.agent import apply_settings, apply_turning, eye, walk
from sims.checked import check_command
from sims.combat import apply_damage, cooldown_scale, knockback_velocity
from sims.commands import Command
from sims.crafting import craft
from sims.grid import unflat_index, write_block
from sims.noise import tick_uniform
from sims.physics import look_vector
from sims.ray import cast, ray_box
from sims.state import Agent, Aim, Events, Params, World


def agent_box(agent: Agent) -> tuple[jax.Array, jax.Array]:
    """The agent's box corners."""
    w = const.AGENT_HALF_WIDTH
    return agent.pos - jnp.asarray([w, 0.0, w]), agent.pos + jnp.asarray([w, const.AGENT_HEIGHT, w])


def target_point(world: World, params: Params) -> jax.Array:
    """The target point: the next unplaced blueprint block's centre, else the enemy's centre."""
    done = world.blueprint_done
    first = jnp.argmin(done)
    cell_index = params.blueprint_cells[first]
    has_target = (cell_index >= 0) & ~done[first]
    cell = unflat_index(world.grid, jnp.maximum(cell_index, 0)).astype(jnp.float32) + 0.5
    return jnp.where(has_target, cell, mobs_lib.centre(world.mobs)[0])


def look(world: World, agent: Agent, params: Params) -> tuple[Aim, jax.Array]:
    """Cast the eye ray; returns the Aim (enemy = mob slot 0) and every mob's distance along it."""
    origin = eye(agent)
    direction = look_vector(agent.yaw, agent.pitch)
    hit = cast(world.grid, origin, direction, params.reach, const.RAY_STEPS)
    lo, hi = mobs_lib.boxes(world.mobs)
    t_mobs = jax.vmap(ray_box, in_axes=(None, None, 0, 0))(origin, direction, lo, hi)
    t_mobs = jnp.where(world.mobs.alive, t_mobs, jnp.inf)
    seen = (t_mobs < hit.distance) & (t_mobs <= hit.covered)
    aim = Aim(
        cell=hit.index,
        face=hit.face,
        block=hit.block,
        block_distance=hit.distance,
        enemy_distance=t_mobs[0],
        enemy_targeted=seen[0],
    )
    return aim, jnp.where(seen, t_mobs, jnp.inf)


def _melee(world: World, agent: Agent, t_mobs: jax.Array, params: Params):
    """The held attack swings every tick; the nearest mob on the ray within reach takes the hit."""
    swing = agent.attacking == 1
    nearest = jnp.argmin(t_mobs)
    hits = swing & (t_mobs[nearest] <= params.attack_reach)
    mobs = world.mobs
    kind = mobs.kind[nearest]
    amount = params.attack_damage * cooldown_scale(agent.since_swing, params.attack_cooldown)
    amount = amount * (1.0 - const.ARMOR_REDUCTION * params.mob_armor[kind])
    amount = jnp.where(hits, amount, 0.0)
    health, hurt, last, dealt = apply_damage(
        mobs.health[nearest],
        mobs.hurt_time[nearest],
        mobs.last_damage[nearest],
        amount,
        params.invulnerable_ticks,
    )
    away = mobs.pos[nearest] - agent.pos
    kb = knockback_velocity(
        mobs.vel[nearest],
        jnp.stack([away[0], away[2]]),
        params.knockback * params.mob_knockback_scale[kind],
        mobs.on_ground[nearest],
    )
    landed = dealt > 0
    mobs = mobs.replace(
        health=mobs.health.at[nearest].set(health),
        hurt_time=mobs.hurt_time.at[nearest].set(hurt),
        last_damage=mobs.last_damage.at[nearest].set(last),
        vel=mobs.vel.at[nearest].set(jnp.where(landed, kb, mobs.vel[nearest])),
    )
    agent = agent.replace(since_swing=jnp.where(swing, 0, agent.since_swing + 1).astype(jnp.int32))
    dealt_enemy = jnp.where(nearest == 0, dealt, 0.0)
    return mobs, agent, hits, dealt_enemy


def _hurt_agent(agent: Agent, amount: jax.Array, source: jax.Array, params: Params):
    """Damage the agent (invulnerability rule) and knock it away from `source` (x, z direction)."""
    health, hurt, last, dealt = apply_damage(
        agent.health, agent.hurt_time, agent.last_damage, amount, params.invulnerable_ticks
    )
    kb = knockback_velocity(agent.vel, source, params.knockback, agent.on_ground)
    vel = jnp.where(dealt > 0, kb, agent.vel)
    return agent.replace(health=health, hurt_time=hurt, last_damage=last, vel=vel), dealt


def _advance(world: World, command: Command, params: Params) -> World:
    # Each subsystem runs in a named scope, so profiles (benchmarks/sim_profile.py) can say where
    # a tick's time goes.
    with jax.named_scope("turning"):
        agent = apply_settings(world.agent, command)
        enemy_point = mobs_lib.centre(world.mobs)[0]
        agent = apply_turning(
            agent, command, params, enemy_point, world.mobs.alive[0], target_point(world, params)
        )
    with jax.named_scope("eye_ray"):
        aim, t_mobs = look(world, agent, params)
    enemy_was_alive = world.mobs.alive[0] & (world.mobs.health[0] > 0)

    with jax.named_scope("melee"):
        mobs, agent, hit_mob, dealt = _melee(world, agent, t_mobs, params)
    with jax.named_scope("blocks"):
        agent, mined = blocks.mine(agent, aim, ~hit_mob)
        a_box = agent_box(agent)
        m_box = mobs_lib.boxes(mobs)
        place_index, placed = blocks.placement(
            world.grid, agent, aim, command["place"] & ~mined, a_box, m_box, mobs.alive
        )
        inventory = agent.inventory.at[agent.selected].add(jnp.where(placed, -1, 0))
        drop_item = const.DROP_ITEM[aim.block]
        drop_at = unflat_index(world.grid, jnp.maximum(aim.cell, 0)).astype(jnp.float32) + 0.5
        drops, inventory = blocks.spawn_drop(
            world.drops, inventory, mined & (drop_item > 0), drop_item, drop_at
        )
        inventory, _ = craft(inventory, command["craft"])
        agent = agent.replace(inventory=inventory)
        write_index = jnp.where(mined, aim.cell, place_index)
        write_value = jnp.where(mined, const.Block.AIR, agent.selected)
        also = None
        if params.doors:  # static: only scenarios with two-cell doors trace this
            half_index, half_value, half_do = blocks.door_half(
                world.grid, aim, mined, place_index, placed & (agent.selected == const.Item.DOOR)
            )
            also = (half_index, half_value, half_do & ~world.mission_over)  # the other half
        grid, columns = write_block(
            world.grid, world.columns, write_index, write_value,
            (mined | placed) & ~world.mission_over, also=also,
        )
        bp_match = params.blueprint_cells == write_index
        blueprint_done = jnp.where(
            bp_match & (mined | placed), params.blueprint_blocks == write_value,
            world.blueprint_done,
        )
        if params.doors:
            blueprint_done = jnp.where(
                (params.blueprint_cells == half_index) & half_do,
                params.blueprint_blocks == half_value, blueprint_done,
            )

    with jax.named_scope("walk"):
        agent = walk(columns, agent, command, params)
    with jax.named_scope("drops"):
        drops, agent = blocks.update_drops(columns, grid.shape[1], drops, agent)

    with jax.named_scope("mobs"):
        mobs = mobs.replace(alive=mobs.alive & (mobs.health > 0))
        mobs, attacks = mobs_lib.act(columns, grid.shape[1], mobs, agent.pos, world.tick, params)
    with jax.named_scope("arrows"):
        u = tick_uniform(world.key, world.tick, 4)  # = uniform(fold_in(key, tick), (4,))
        noise = (u[:3] - 0.5) * 3.4641  # unit-variance spread (MC uses a gaussian)
        arrows = world.arrows
        for m in range(mobs.alive.shape[0]):
            arrows = arrows_lib.spawn(
                arrows, attacks.shoot[m], attacks.arrow_start[m], attacks.arrow_aim[m], noise,
                params,
            )
        lo, hi = agent_box(agent)
        arrows, arrow_hits, arrow_dirs = arrows_lib.fly(
            columns, grid.shape[1], arrows, lo, hi, params
        )

    with jax.named_scope("damage"):
        # Hits landing in one tick: under MC's invulnerability rule only the largest one counts.
        arrow_damage = jnp.floor(
            params.arrow_damage_min
            + jnp.minimum(u[3], 0.999) * (params.arrow_damage_max - params.arrow_damage_min + 1.0)
        )
        away = agent.pos[None, :] - mobs.pos
        amounts = jnp.concatenate(
            [attacks.melee + attacks.explosion, jnp.where(arrow_hits, arrow_damage, 0.0)]
        )
        sources = jnp.concatenate(
            [jnp.stack([away[:, 0], away[:, 2]], -1), arrow_dirs[:, jnp.asarray([0, 2])]]
        )
        worst = jnp.argmax(amounts)
        agent, taken = _hurt_agent(agent, amounts[worst], sources[worst], params)
        agent = agent.replace(hurt_time=jnp.maximum(agent.hurt_time - 1, 0))

    with jax.named_scope("mission"):
        enemy_killed = enemy_was_alive & (mobs.health[0] <= 0)
        mobs = mobs.replace(alive=mobs.alive & (mobs.health > 0))
        agent_died = (world.agent.health > 0) & (agent.health <= 0)
        tick = world.tick + 1
        house_built = jnp.any(params.blueprint_cells >= 0) & jnp.all(blueprint_done)
        over = (
            (params.ends_on_enemy_death & ~mobs.alive[0])
            | (agent.health <= 0)
            | house_built
            | (tick >= params.time_limit)
        )
    events = Events(
        damage_dealt=dealt,
        damage_taken=taken,
        enemy_killed=enemy_killed,
        agent_died=agent_died,
        placed=placed,
        mined=mined,
    )
    return World(
        grid=grid,
        columns=columns,
        agent=agent,
        mobs=mobs,
        arrows=arrows,
        drops=drops,
        aim=aim,
        events=events,
        blueprint_done=blueprint_done,
        tick=tick,
        mission=world.mission,
        mission_over=over,
        key=world.key,
    )


def empty_events() -> Events:
    """Events of a step in which nothing happened."""
    f, b = jnp.asarray(0.0), jnp.asarray(False)
    return Events(damage_dealt=f, damage_taken=f, enemy_killed=b, agent_died=b, placed=b, mined=b)


def step(world: World, command: Command, params: Params, *, checked: bool = False) -> World:
    """Advance one world by one tick under `command` (a frozen world only clears its events).

    `checked=True` (a Python bool, static under jit) first checks the command's fields by name
    and neutralises non-finite values (`sims.checked.check_command`): for commands from outside
    the project's trees. The default trusts the command."""
    if checked:
        command = check_command(command)
    new = _advance(world, command, params)
    with jax.named_scope("freeze"):
        frozen = world.mission_over
        old = world.replace(events=empty_events())
        old = old.replace(grid=new.grid, columns=new.columns)  # writes already skip frozen worlds
        return jax.tree.map(lambda a, b: jnp.where(frozen, a, b), old, new)


def checked_step(world: World, command: Command, params: Params) -> World:
    """`step(world, command, params, checked=True)`, as a plain function to jit or vmap."""
    return step(world, command, params, checked=True)

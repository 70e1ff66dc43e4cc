"""Scenarios: a world generator plus parameter sets, built by name with `make_scenario`.

`skeleton_arena` (Experiment 1), `obstacle_arena` (2), `mob_rotation` (3), `house_building` (4).
`reset(key, params, static, mission)` generates one world of the scenario `static` names.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from sims import constants as const
from sims import house, worldgen
from sims.arrows import arrows_in_flight
from sims.grid import block_at, solid_columns
from sims.state import Agent, Aim, Arrows, Drops, Events, Mobs, Params, StaticParams, World
from sims.step import look
from sims.validate import ScenarioError, check_parameters

_HOUSE_ORIGIN = (10, 4, 10)  # house_building: the blueprint's corner (x, ground y, z)
_HOUSE_SIZE = 5

SCENARIOS: dict[str, tuple[dict, dict]] = {
    "skeleton_arena": (dict(), dict()),
    "obstacle_arena": (dict(walls=True, pen=True, n_obstacles=12), dict()),
    "mob_rotation": (dict(walls=True, pen=True, n_obstacles=12, n_mob_types=3), dict()),
    "house_building": (
        dict(
            grid_shape=(24, 12, 24),
            terrain=True,
            n_trees=6,
            blueprint=worldgen.house_blueprint(*_HOUSE_ORIGIN, size=_HOUSE_SIZE),
        ),
        dict(ends_on_enemy_death=False, time_limit=30000, doors=True),
    ),
}
"""name -> (StaticParams overrides, Params overrides)."""


def make_scenario(name: str, **overrides: object) -> tuple[Params, StaticParams]:
    """(params, static) of a named scenario; keyword overrides may name any Params or StaticParams
    field (`roof=False` drops the house's roof). Refuses settings that cannot work."""
    if name not in SCENARIOS:
        raise ScenarioError(f"unknown scenario {name!r}; known: {sorted(SCENARIOS)}")
    static_kw, params_kw = dict(SCENARIOS[name][0]), dict(SCENARIOS[name][1])
    static_names = {f.name for f in dataclasses.fields(StaticParams)}
    param_names = {f.name for f in dataclasses.fields(Params)}
    roof = overrides.pop("roof", None)
    for k, v in overrides.items():
        if k in static_names:
            static_kw[k] = v
        elif k in param_names:
            params_kw[k] = v
        else:
            raise ScenarioError(f"{name}: unknown parameter {k!r}")
    if roof is not None:
        if name != "house_building":
            raise ScenarioError(f"{name}: 'roof' applies to house_building only")
        if "blueprint" not in overrides:
            static_kw["blueprint"] = worldgen.house_blueprint(*_HOUSE_ORIGIN, roof=bool(roof))
    if "grid_shape" in static_kw and "arena_size" not in static_kw:
        static_kw["arena_size"] = min(static_kw["grid_shape"][0], static_kw["grid_shape"][2])
    static = StaticParams(scenario=name, **static_kw)
    check_parameters(static, Params(**params_kw))  # per-field rules: sims/validate.py
    validate(static, Params(**params_kw))
    cells, blocks = _blueprint_arrays(static)
    params = Params(**params_kw, blueprint_cells=cells, blueprint_blocks=blocks).as_arrays()
    return params, static


def validate(static: StaticParams, params: Params) -> None:
    """Raise ScenarioError naming the culprit for settings that cannot work."""
    X, Y, Z = static.grid_shape
    name = static.scenario
    if min(X, Y, Z) < 4:
        raise ScenarioError(f"{name}: grid_shape {static.grid_shape} is too small (each side >= 4)")
    if static.arena_size > min(X, Z):
        raise ScenarioError(
            f"{name}: arena_size {static.arena_size} is larger than the grid "
            f"{static.grid_shape} (x and z)"
        )
    for field in ("n_mobs", "n_arrows", "n_drops", "n_mob_types"):
        if getattr(static, field) < 1:
            raise ScenarioError(f"{name}: pool size {field}={getattr(static, field)} must be >= 1")
    interval = int(np.min(np.asarray(params.skeleton_shoot_interval)))
    needed = static.n_mobs * arrows_in_flight(interval)
    if static.n_arrows < needed:
        raise ScenarioError(
            f"{name}: pool size n_arrows={static.n_arrows} loses shots: {static.n_mobs} mob(s) "
            f"shooting every {interval + 1} ticks keep up to {needed} arrows in flight"
        )
    if static.n_mob_types > const.N_MOB_TYPES:
        raise ScenarioError(f"{name}: n_mob_types={static.n_mob_types} exceeds {const.N_MOB_TYPES}")
    for i, (x, y, z, b) in enumerate(static.blueprint):
        if not (0 <= x < X and 0 <= y < Y and 0 <= z < Z):
            raise ScenarioError(
                f"{name}: blueprint block {i} at {(x, y, z)} is outside the world "
                f"{static.grid_shape}"
            )
        if b not in (
            int(const.Block.PLANKS),
            int(const.Block.DOOR),
            int(const.Block.DIRT),
            int(const.Block.LOG),
            int(const.Block.STONE),
        ):
            raise ScenarioError(
                f"{name}: blueprint block {i} has block id {b}, not a placeable block"
            )
    ground = house.site(static.blueprint, static.grid_shape)[1] if static.terrain else 1
    house.check_blueprint(static.blueprint, static.grid_shape, ground, name)  # legal order
    if static.pen and static.n_obstacles > (X - 4) * (Z - 4) - 60:
        raise ScenarioError(f"{name}: n_obstacles={static.n_obstacles} does not fit the arena")
    d = float(params.enemy_distance)
    if static.n_mob_types and d + 2 * float(params.spawn_jitter) > min(X, Z) - 4:
        raise ScenarioError(
            f"{name}: enemy_distance={d} does not fit in the arena {static.grid_shape}"
        )
    if int(params.mob_type) >= const.N_MOB_TYPES:
        raise ScenarioError(f"{name}: mob_type={params.mob_type} is not a MobType")
    for i, c in static.start_items:
        if not 0 <= i < const.N_ITEMS or c < 0:
            raise ScenarioError(f"{name}: start_items entry {(i, c)} is not (item id, count >= 0)")


def _blueprint_arrays(static: StaticParams) -> tuple[tuple[int, ...], tuple[int, ...]]:
    _, Y, Z = static.grid_shape
    if not static.blueprint:
        return (-1,), (0,)
    cells = tuple((x * Y + y) * Z + z for x, y, z, _ in static.blueprint)
    return cells, tuple(b for *_, b in static.blueprint)


def _agent(pos: jax.Array, yaw: jax.Array, params: Params, static: StaticParams) -> Agent:
    inventory = jnp.zeros(const.N_ITEMS, jnp.int32)
    for item, count in static.start_items:
        inventory = inventory.at[item].set(count)
    i32, f32 = jnp.int32, jnp.float32
    return Agent(
        pos=pos.astype(f32),
        vel=jnp.zeros(3, f32),
        yaw=jnp.asarray(yaw, f32),
        pitch=jnp.asarray(0.0, f32),
        on_ground=jnp.asarray(True),
        health=jnp.asarray(params.agent_max_health, f32),
        inventory=inventory,
        selected=jnp.asarray(0, i32),
        forward=jnp.asarray(0, i32),
        strafe=jnp.asarray(0, i32),
        attacking=jnp.asarray(0, i32),
        since_swing=jnp.asarray(100, i32),
        hurt_time=jnp.asarray(0, i32),
        last_damage=jnp.asarray(0.0, f32),
        mining_cell=jnp.asarray(-1, i32),
        mining_progress=jnp.asarray(0.0, f32),
    )


def _mobs(
    enemy_pos: jax.Array, kind: jax.Array, alive: jax.Array, params: Params, static: StaticParams
) -> Mobs:
    M = static.n_mobs
    kinds = jnp.full((M,), kind, jnp.int32)
    return Mobs(
        alive=jnp.zeros(M, bool).at[0].set(alive),
        kind=kinds,
        pos=jnp.broadcast_to(enemy_pos.astype(jnp.float32), (M, 3)),
        vel=jnp.zeros((M, 3), jnp.float32),
        on_ground=jnp.ones(M, bool),
        health=params.mob_health[kinds].astype(jnp.float32),
        cooldown=jnp.full((M,), 20, jnp.int32),
        fuse=jnp.zeros(M, jnp.int32),
        hurt_time=jnp.zeros(M, jnp.int32),
        last_damage=jnp.zeros(M, jnp.float32),
    )


def _empty_aim() -> Aim:
    return Aim(
        cell=jnp.asarray(-1, jnp.int32),
        face=jnp.asarray(0, jnp.int32),
        block=jnp.asarray(0, jnp.int32),
        block_distance=jnp.asarray(jnp.inf, jnp.float32),
        enemy_distance=jnp.asarray(jnp.inf, jnp.float32),
        enemy_targeted=jnp.asarray(False),
    )


def _generate(key: jax.Array, params: Params, static: StaticParams):
    """(grid, agent feet, agent yaw, enemy feet, enemy alive) for the scenario."""
    shape = static.grid_shape
    k_pos, k_grid = jax.random.split(key)
    if static.terrain:
        site, g, start = house.site(static.blueprint, shape)
        if static.layout_seed >= 0:  # a fixed layout, the same for every reset key
            k_grid = jax.random.key(static.layout_seed)
        grid = worldgen.terrain_with_trees(k_grid, shape, site, g, static.n_trees)
        agent = jnp.asarray(start)
        return (
            grid,
            agent,
            jnp.asarray(0.0),
            agent + jnp.asarray([0.0, 0.0, 1.0]),
            jnp.asarray(False),
        )
    margin = 2.5 if static.walls else 1.5
    a_xz, e_xz, yaw = worldgen.duel_positions(
        k_pos, shape, params.enemy_distance, params.spawn_jitter, margin
    )
    grid = worldgen.walled_arena(
        k_grid, shape, a_xz, e_xz, static.n_obstacles, static.walls, static.pen
    )
    agent = jnp.asarray([a_xz[0], 1.0, a_xz[1]])
    enemy = jnp.asarray([e_xz[0], 1.0, e_xz[1]])
    return grid, agent, yaw, enemy, jnp.asarray(True)


def with_grid(world: World, grid: jax.Array) -> World:
    """`world` with its grid replaced by `grid` and the solid-column masks rebuilt to match."""
    grid = jnp.asarray(grid, world.grid.dtype)
    return world.replace(grid=grid, columns=solid_columns(grid))


def reset(
    key: jax.Array, params: Params, static: StaticParams, mission: jax.Array | int = 0
) -> World:
    """Generate one world of the scenario. The enemy type is `params.mob_type`, or with -1 the
    mission counter modulo `static.n_mob_types` (mob rotation)."""
    k_gen, k_world = jax.random.split(key)
    mission = jnp.asarray(mission, jnp.int32)
    grid, agent_pos, yaw, enemy_pos, enemy_alive = _generate(k_gen, params, static)
    kind = jnp.where(params.mob_type >= 0, params.mob_type, mission % static.n_mob_types)
    agent = _agent(agent_pos, yaw, params, static)
    mobs = _mobs(enemy_pos, kind, enemy_alive, params, static)
    A, D = static.n_arrows, static.n_drops
    f32 = jnp.float32
    arrows = Arrows(
        alive=jnp.zeros(A, bool),
        pos=jnp.zeros((A, 3), f32),
        vel=jnp.zeros((A, 3), f32),
        age=jnp.zeros(A, jnp.int32),
    )
    drops = Drops(
        alive=jnp.zeros(D, bool),
        pos=jnp.zeros((D, 3), f32),
        item=jnp.zeros(D, jnp.int32),
        age=jnp.zeros(D, jnp.int32),
    )
    cells = params.blueprint_cells
    X, Y, Z = static.grid_shape
    cell3 = jnp.stack([cells // (Y * Z), (cells // Z) % Y, cells % Z], -1)
    done = (cells < 0) | (block_at(grid, cell3) == params.blueprint_blocks)
    f, b = jnp.asarray(0.0, f32), jnp.asarray(False)
    world = World(
        grid=grid,
        columns=solid_columns(grid),
        agent=agent,
        mobs=mobs,
        arrows=arrows,
        drops=drops,
        aim=_empty_aim(),
        events=Events(
            damage_dealt=f, damage_taken=f, enemy_killed=b, agent_died=b, placed=b, mined=b
        ),
        blueprint_done=done,
        tick=jnp.asarray(0, jnp.int32),
        mission=mission,
        mission_over=jnp.asarray(False),
        key=k_world,
    )
    aim, _ = look(world, agent, params)  # the first observation's aim
    return world.replace(aim=aim)

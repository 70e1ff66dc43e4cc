"""The world pytree and its two parameter tiers: traced `Params` and hashable `StaticParams`.

A `World` holds one world; `jax.vmap` adds the batch axis. `Params` numbers may differ across a
batch of worlds; `StaticParams` fix shapes and the generator, so they are closed over by `jit`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from sims import constants as const


@struct.dataclass
class Agent:
    """The player: continuous body, Malmö's persisting settings, combat timers, inventory."""

    pos: jax.Array  # f32 (3,) feet centre, blocks
    vel: jax.Array  # f32 (3,) knock-back (x, z) and vertical (y) velocity, blocks/tick
    yaw: jax.Array  # f32 () degrees, MC convention: 0 looks +z, 90 looks -x
    pitch: jax.Array  # f32 () degrees, positive looks down
    on_ground: jax.Array  # bool ()
    health: jax.Array  # f32 ()
    inventory: jax.Array  # i32 (n_items,)
    selected: jax.Array  # i32 () item id
    forward: jax.Array  # i32 () -1 back, 0 stop, 1 forward
    strafe: jax.Array  # i32 () -1 left, 0 stop, 1 right
    attacking: jax.Array  # i32 () 0 / 1, the held attack button
    since_swing: jax.Array  # i32 () ticks since the last swing (attack cool-down)
    hurt_time: jax.Array  # i32 () invulnerability ticks left
    last_damage: jax.Array  # f32 () damage of the hit that started the invulnerability
    mining_cell: jax.Array  # i32 () flat index of the block being mined, -1 none
    mining_progress: jax.Array  # f32 () ticks of mining spent on it


@struct.dataclass
class Mobs:
    """A fixed pool of mobs; slot 0 is the scenario's enemy."""

    alive: jax.Array  # bool (M,)
    kind: jax.Array  # i32 (M,) MobType
    pos: jax.Array  # f32 (M, 3)
    vel: jax.Array  # f32 (M, 3)
    on_ground: jax.Array  # bool (M,)
    health: jax.Array  # f32 (M,)
    cooldown: jax.Array  # i32 (M,) ticks to the next shot / melee hit
    fuse: jax.Array  # i32 (M,) creeper fuse ticks
    hurt_time: jax.Array  # i32 (M,)
    last_damage: jax.Array  # f32 (M,)


@struct.dataclass
class Arrows:
    """A fixed pool of arrows in flight."""

    alive: jax.Array  # bool (A,)
    pos: jax.Array  # f32 (A, 3)
    vel: jax.Array  # f32 (A, 3)
    age: jax.Array  # i32 (A,)


@struct.dataclass
class Drops:
    """A fixed pool of dropped-item entities."""

    alive: jax.Array  # bool (D,)
    pos: jax.Array  # f32 (D, 3)
    item: jax.Array  # i32 (D,)
    age: jax.Array  # i32 (D,)


@struct.dataclass
class Aim:
    """What the eye ray saw in the last step (after turning, before moving), as its actions used."""

    cell: jax.Array  # i32 () flat index of the aimed block, -1 none within reach
    face: jax.Array  # i32 () face id 1..6 (constants.FACE_NORMALS), 0 none
    block: jax.Array  # i32 () aimed block id, 0 none
    block_distance: jax.Array  # f32 () eye to the aimed block (inf: none)
    enemy_distance: jax.Array  # f32 () eye to the enemy's box along the ray (inf: missed)
    enemy_targeted: jax.Array  # bool () enemy hit before any block


@struct.dataclass
class Events:
    """What happened during the last step: the inputs of reward functions."""

    damage_dealt: jax.Array  # f32 () to the enemy (slot 0)
    damage_taken: jax.Array  # f32 ()
    enemy_killed: jax.Array  # bool ()
    agent_died: jax.Array  # bool ()
    placed: jax.Array  # bool () a block was placed
    mined: jax.Array  # bool () a block was mined


@struct.dataclass
class World:
    """One world: grid, agent, entity pools, mission bookkeeping.

    `columns` caches which cells of the grid are solid, one bit per cell, so collision reads 9
    numbers instead of a 3 x Y x 3 block window; `step` updates it with every block it writes.
    Code that replaces the grid must replace the masks too: `sims.with_grid(world, grid)`."""

    grid: jax.Array  # i8 (X, Y, Z) block ids
    columns: jax.Array  # uint8/16/32 (X, Z) solid cells of each column, bit y (grid.solid_columns)
    agent: Agent
    mobs: Mobs
    arrows: Arrows
    drops: Drops
    aim: Aim
    events: Events
    blueprint_done: jax.Array  # bool (n_blueprint,) blueprint cells holding their block
    tick: jax.Array  # i32 ()
    mission: jax.Array  # i32 () mission counter (mob rotation)
    mission_over: jax.Array  # bool ()
    key: jax.Array  # the world's own key; per-tick noise is fold_in(key, tick)


@struct.dataclass
class Params:
    """Traced numbers (defaults from sims.constants); a batch of worlds may differ in them."""

    walk_speed: jax.Array | float = const.WALK_SPEED
    sneak_speed: jax.Array | float = const.SNEAK_SPEED
    gravity: jax.Array | float = const.GRAVITY
    jump_velocity: jax.Array | float = const.JUMP_VELOCITY
    turn_limit: jax.Array | float = const.TURN_LIMIT
    reach: jax.Array | float = const.REACH
    attack_reach: jax.Array | float = const.ATTACK_REACH
    attack_cooldown: jax.Array | float = const.ATTACK_COOLDOWN
    attack_damage: jax.Array | float = const.ATTACK_DAMAGE
    knockback: jax.Array | float = const.KNOCKBACK
    invulnerable_ticks: jax.Array | int = const.INVULNERABLE_TICKS
    agent_max_health: jax.Array | float = const.AGENT_MAX_HEALTH
    observe_range: jax.Array | float = const.OBSERVE_RANGE
    mob_health: jax.Array | tuple = const.MOB_HEALTH
    mob_armor: jax.Array | tuple = const.MOB_ARMOR
    mob_speed: jax.Array | tuple = const.MOB_SPEED
    mob_knockback_scale: jax.Array | tuple = const.MOB_KNOCKBACK_SCALE
    skeleton_near: jax.Array | float = const.SKELETON_NEAR
    skeleton_far: jax.Array | float = const.SKELETON_FAR
    skeleton_shoot_range: jax.Array | float = const.SKELETON_SHOOT_RANGE
    skeleton_shoot_interval: jax.Array | int = const.SKELETON_SHOOT_INTERVAL
    arrow_speed: jax.Array | float = const.ARROW_SPEED
    arrow_inaccuracy: jax.Array | float = const.ARROW_INACCURACY
    arrow_damage_min: jax.Array | float = const.ARROW_DAMAGE_MIN
    arrow_damage_max: jax.Array | float = const.ARROW_DAMAGE_MAX
    zombie_reach: jax.Array | float = const.ZOMBIE_REACH
    zombie_damage: jax.Array | float = const.ZOMBIE_DAMAGE
    zombie_attack_interval: jax.Array | int = const.ZOMBIE_ATTACK_INTERVAL
    creeper_fuse: jax.Array | int = const.CREEPER_FUSE
    creeper_ignite_range: jax.Array | float = const.CREEPER_IGNITE_RANGE
    creeper_cancel_range: jax.Array | float = const.CREEPER_CANCEL_RANGE
    explosion_power: jax.Array | float = const.EXPLOSION_POWER
    enemy_distance: jax.Array | float = 10.0  # thesis: agent and skeleton start 10 blocks apart
    spawn_jitter: jax.Array | float = 1.0  # choice: random offset of the start positions, blocks
    time_limit: jax.Array | int = 1000  # ticks before a mission ends
    mob_type: jax.Array | int = -1  # enemy type; -1: from the mission counter (rotation)
    ends_on_enemy_death: jax.Array | bool = True  # combat missions end when the enemy dies
    blueprint_cells: jax.Array | tuple = (-1,)  # flat grid indices in placement order, -1 padding
    blueprint_blocks: jax.Array | tuple = (0,)  # block id wanted at each blueprint cell
    # static (closed over by jit): doors are two cells high; off, a door is one cell and the
    # step skips the second write (the fight scenarios pay nothing for it)
    doors: bool = struct.field(pytree_node=False, default=False)

    def as_arrays(self) -> Params:
        """The same parameters as jnp arrays with fixed dtypes (what `reset`/`step` trace)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not f.metadata.get("pytree_node", True):
                out[f.name] = v
                continue
            default = f.default
            if isinstance(default, tuple):
                default = default[0]
            if isinstance(default, bool):
                dtype = jnp.bool_
            elif isinstance(default, int):
                dtype = jnp.int32
            else:
                dtype = jnp.float32
            out[f.name] = jnp.asarray(v, dtype=dtype)
        return Params(**out)


@dataclasses.dataclass(frozen=True)
class StaticParams:
    """Shapes and world-generator settings: hashable, closed over by `jit`."""

    scenario: str = "skeleton_arena"
    grid_shape: tuple[int, int, int] = (24, 8, 24)  # (X, Y, Z) blocks
    arena_size: int = 24  # side of the square play area, blocks
    n_mobs: int = 1
    n_arrows: int = 2  # arrows.arrows_in_flight(SKELETON_SHOOT_INTERVAL) per mob
    n_drops: int = 4
    n_mob_types: int = 1  # mob types in rotation (pool worlds cycle through them)
    n_obstacles: int = 0
    walls: bool = False  # a wall around the arena
    pen: bool = False  # the agent starts in a pen with a one-block rim
    n_trees: int = 0
    terrain: bool = False  # elevated terrain from a seeded generator
    layout_seed: int = -1  # terrain and trees: from this seed when >= 0 (fixed), else the reset key
    blueprint: tuple[tuple[int, int, int, int], ...] = ()  # (x, y, z, block), in placement order
    start_items: tuple[tuple[int, int], ...] = ()  # (item, count) in the inventory at the start

    @property
    def n_blueprint(self) -> int:
        """Number of blueprint blocks (at least 1 so arrays keep a shape)."""
        return max(len(self.blueprint), 1)

"""Every number that shapes the world's behaviour, with its unit and where it comes from.

Units: lengths in blocks (1 block = 1 m), time in ticks (20 ticks = 1 s, Minecraft's game tick),
speeds in blocks/tick, damage and health in half-hearts (Minecraft's hit points).
"MC" means Minecraft Java Edition's published value (minecraft.wiki), "thesis" the thesis text,
"choice" a simplification made here.
"""

from __future__ import annotations

from enum import IntEnum

import jax.numpy as jnp
import numpy as np

TICKS_PER_SECOND = 20  # MC game tick rate

# --- agent body (MC player) ---
AGENT_HALF_WIDTH = 0.3  # MC player hit box 0.6 wide
AGENT_HEIGHT = 1.8  # MC player hit box 1.8 tall
AGENT_EYE = 1.62  # MC eye height above the feet
AGENT_MAX_HEALTH = 20.0  # MC / thesis: "Health is 20 for both"

# --- motion (MC) ---
WALK_SPEED = 4.317 / TICKS_PER_SECOND  # MC walking 4.317 m/s
SNEAK_SPEED = 1.31 / TICKS_PER_SECOND  # MC sneaking 1.31 m/s ("move slowly" in the thesis)
GRAVITY = 0.08  # MC entity gravity, blocks/tick^2
AIR_DRAG = 0.98  # MC vertical drag per tick
JUMP_VELOCITY = 0.42  # MC jump impulse, blocks/tick: peak height about 1.25 blocks
MAX_FALL_SPEED = 0.9  # choice: caps the fall so one tick never crosses a whole block (MC: 3.92)
GROUND_FRICTION = (
    0.546  # MC horizontal velocity kept per tick on the ground (0.6 slipperiness x 0.91)
)
TURN_LIMIT = 30.0  # choice: degrees of yaw (and pitch) change per tick for `turn`
PITCH_LIMIT = 90.0  # MC pitch range [-90, 90], positive looks down

# --- combat (MC 1.9+ attack cool-down) ---
REACH = 3.5  # thesis: "A block needs to be within 3.5 distance units"; also `enemy in range?`
SAFE_DISTANCE = 2.5  # thesis (trees.md, Experiment 1): `safe distance?` is enemy distance > 2.5
ATTACK_REACH = 3.0  # MC survival entity reach from the eye
ATTACK_COOLDOWN = (
    5.0  # MC: 20 / attack speed ticks; the empty hand's attack speed is 4/s (a sword's 1.6/s: 12.5)
)
# MC damage scale t ticks after the last swing: 0.2 + 0.8 * clip((t + 0.5) / cool-down, 0, 1)^2
ATTACK_DAMAGE = 2.0  # thesis Table 2: unarmed hits reward 5..20 = 10 x damage, so full-strength 2
KNOCKBACK = 0.4  # MC knock-back strength, blocks/tick horizontal (and vertical lift when on ground)
INVULNERABLE_TICKS = 10  # MC: after damage, further damage only applies where it exceeds the last
# Cell boundaries the eye ray crosses: a ray of length L crosses at most L * sqrt(3) + 3 of them,
# so 10 cover the thesis's reach of 3.5 blocks in any direction (beyond it `enemy targeted?` is
# only reported where the ray's examined stretch reaches the enemy).
RAY_STEPS = 10
OBSERVE_RANGE = 32.0  # choice: `enemy close?` holds when alive within this distance (whole arena)

# --- mobs ---
MOB_HALF_WIDTH = 0.3  # MC skeleton/zombie/creeper are 0.6 wide
MOB_HEIGHT = (1.99, 1.95, 1.7)  # MC hit box heights: skeleton, zombie, creeper
MOB_EYE = (1.74, 1.74, 1.445)  # MC eye heights
MOB_HEALTH = (20.0, 20.0, 20.0)  # MC: 20 each
MOB_ARMOR = (0.0, 2.0, 0.0)  # MC: zombies have 2 armour points ("more health", thesis Section 6)
ARMOR_REDUCTION = 0.04  # MC: each armour point removes 4% of damage
MOB_SPEED = (0.125, 0.09, 0.125)  # choice near MC's ~2.5 m/s; zombie slower (thesis Section 6)
MOB_KNOCKBACK_SCALE = (1.0, 0.5, 1.0)  # choice: the zombie "cannot be knocked back as far" (thesis)

SKELETON_NEAR = 4.0  # choice: backs off when closer than this (MC skeletons keep their distance)
SKELETON_FAR = 8.0  # choice: approaches when farther than this
SKELETON_SHOOT_RANGE = 15.0  # MC skeleton attack range
SKELETON_SHOOT_INTERVAL = 40  # MC: 2 s between shots outside hard difficulty
ARROW_SPEED = 1.6  # MC skeleton arrow launch speed, blocks/tick
ARROW_GRAVITY = 0.05  # MC arrow gravity, blocks/tick^2
ARROW_DRAG = 0.99  # MC arrow drag per tick in air
ARROW_INACCURACY = 6.0  # MC normal difficulty: 14 - 4 x 2
ARROW_SPREAD = 0.0075  # MC: gaussian noise scale per unit of inaccuracy
ARROW_DAMAGE_MIN = 2.0  # MC normal-difficulty skeleton arrow: 2..4
ARROW_DAMAGE_MAX = 4.0
ARROW_LIFETIME = 60  # choice: ticks before an arrow in flight disappears

ZOMBIE_REACH = 1.5  # choice: centre distance at which a zombie's melee lands
ZOMBIE_DAMAGE = 3.0  # MC zombie melee on normal difficulty
ZOMBIE_ATTACK_INTERVAL = 20  # MC: one hit per second

CREEPER_FUSE = 30  # MC: 1.5 s fuse
CREEPER_IGNITE_RANGE = 3.0  # MC: starts to swell within 3 blocks
CREEPER_CANCEL_RANGE = 7.0  # MC: stops swelling beyond 7 blocks
EXPLOSION_POWER = 3.0  # MC creeper explosion power
# MC explosion damage: impact = (1 - d / (2 power)) * exposure;
# damage = (impact^2 + impact) / 2 * 7 * 2 power + 1

# --- items and blocks ---
PICKUP_DELAY = 10  # MC block drops wait 10 ticks before they can be picked up
PICKUP_REACH_XZ = 1.3  # MC: player box inflated by 1 block horizontally (0.3 + 1)
PICKUP_REACH_Y = 0.5  # MC: and by 0.5 vertically
ITEM_FALL_SPEED = (
    0.25  # choice: dropped items fall at a constant rate until resting on a solid block
)
DOOR_HEIGHT = 2  # MC: a door fills two cells, placed as its lower cell with the one above free

# --- house building (Experiment 4) ---
FIND_RADIUS = 35  # choice: cells from the eye's cell the Find scan searches; it spans the
# house world (24 x 12 x 24) from any cell, so Find never misses a log the world still has
DROP_NEAR = 8.0  # choice: blocks from the eye within which a dropped item "lies near"
AT_TARGET = 0.5  # thesis: "At the target, meaning within 0.5 distance units" (horizontal, feet)
LAYOUT_SEED = 0  # choice: `layout_seed` of the thesis's fixed world (its own seed is not given)
STAND_OFF = 1.5  # choice: blocks outside the house's rim a builder stands to place a rim block
NO_DISTANCE = 100.0  # choice: the distance reported when there is nothing of a kind to measure to


class Block(IntEnum):
    """Block ids stored in the voxel grid (int8)."""

    AIR = 0
    GRASS = 1
    DIRT = 2
    STONE = 3
    LOG = 4
    LEAVES = 5
    PLANKS = 6
    DOOR = 7  # two cells high (both halves DOOR), always open (passable) - choice: MC's open door
    # has a thin collision box
    WALL = 8  # unbreakable arena wall and obstacle (MC bedrock)


N_BLOCKS = len(Block)


class Item(IntEnum):
    """Inventory slots. Placeable items share their block's id; 0 is the empty hand."""

    HAND = 0
    DIRT = 2
    STONE = 3
    LOG = 4
    PLANKS = 6
    DOOR = 7


N_ITEMS = N_BLOCKS  # inventory indexed by block/item id; unused slots stay 0


class MobType(IntEnum):
    """Enemy types, as `obs["enemy_type"]` reports them."""

    SKELETON = 0
    ZOMBIE = 1
    CREEPER = 2


N_MOB_TYPES = len(MobType)

_INF = np.float32(np.inf)
# MC hand-breaking time = hardness x 1.5 s (x 5 s where the hand cannot harvest), in ticks.
_HARDNESS_TICKS = {
    Block.AIR: _INF,
    Block.GRASS: 0.6 * 1.5 * 20,
    Block.DIRT: 0.5 * 1.5 * 20,
    Block.STONE: 1.5 * 5 * 20,
    Block.LOG: 2.0 * 1.5 * 20,
    Block.LEAVES: 0.2 * 1.5 * 20,
    Block.PLANKS: 2.0 * 1.5 * 20,
    Block.DOOR: 3.0 * 1.5 * 20,
    Block.WALL: _INF,
}
# MC drops when mined by hand: grass gives dirt, stone and leaves give nothing (0).
_DROP = {
    Block.AIR: 0,
    Block.GRASS: Item.DIRT,
    Block.DIRT: Item.DIRT,
    Block.STONE: 0,
    Block.LOG: Item.LOG,
    Block.LEAVES: 0,
    Block.PLANKS: Item.PLANKS,
    Block.DOOR: Item.DOOR,
    Block.WALL: 0,
}
_SOLID = {b: b not in (Block.AIR, Block.DOOR) for b in Block}

SOLID = jnp.asarray([_SOLID[b] for b in Block], dtype=bool)
"""Blocks the agent and mobs collide with (the ray stops at every non-air block)."""
HARDNESS_TICKS = jnp.asarray([_HARDNESS_TICKS[b] for b in Block], dtype=jnp.float32)
"""Ticks of held attack needed to mine each block by hand (inf: cannot be mined)."""
DROP_ITEM = jnp.asarray([_DROP[b] for b in Block], dtype=jnp.int32)
"""Item each block drops when mined (0: nothing)."""
PLACEABLE = jnp.asarray(
    [i in (Item.DIRT, Item.STONE, Item.LOG, Item.PLANKS, Item.DOOR) for i in range(N_ITEMS)],
    dtype=bool,
)
"""Items that can be placed as a block (the block with the same id)."""


class Recipe(IntEnum):
    """Crafting recipes; the door takes two crafting steps from logs (logs -> planks -> door)."""

    PLANKS = 0  # MC: 1 log -> 4 planks
    DOOR = 1  # MC (1.9+): 6 planks -> 3 doors


N_RECIPES = len(Recipe)
_RECIPE_IN = np.zeros((N_RECIPES, N_ITEMS), np.int32)
_RECIPE_OUT = np.zeros((N_RECIPES, N_ITEMS), np.int32)
_RECIPE_IN[Recipe.PLANKS, Item.LOG] = 1
_RECIPE_OUT[Recipe.PLANKS, Item.PLANKS] = 4
_RECIPE_IN[Recipe.DOOR, Item.PLANKS] = 6
_RECIPE_OUT[Recipe.DOOR, Item.DOOR] = 3
RECIPE_IN = jnp.asarray(_RECIPE_IN)
"""Items each recipe consumes, (n_recipes, n_items)."""
RECIPE_OUT = jnp.asarray(_RECIPE_OUT)
"""Items each recipe produces, (n_recipes, n_items)."""

FACE_NORMALS = jnp.asarray(
    [[0, 0, 0], [-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], jnp.int32
)
"""Face ids 1..6 as outward normals of the aimed block (-x, +x, -y, +y, -z, +z); 0 is no face."""

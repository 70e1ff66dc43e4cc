"""Changing the grid: mining the aimed block over time, placing the selected block against the aimed
face, and the dropped items mining leaves (falling, picked up when the agent is close)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sims import constants as const
from sims.fusion import fence
from sims.grid import block_at, flat_index, in_bounds, solid_in_columns, unflat_index
from sims.lookup import take
from sims.state import Agent, Aim, Drops


def mine(agent: Agent, aim: Aim, mining_allowed: jax.Array) -> tuple[Agent, jax.Array]:
    """Advance mining of the aimed block while attack is held on it; a new block restarts the count.
    Returns (agent, finished) where `finished` means the aimed block breaks this tick."""
    on_block = mining_allowed & (agent.attacking == 1) & (aim.cell >= 0)
    same = on_block & (aim.cell == agent.mining_cell)
    progress = jnp.where(same, agent.mining_progress + 1.0, jnp.where(on_block, 1.0, 0.0))
    finished = on_block & (progress >= take(const.HARDNESS_TICKS, aim.block))
    agent = agent.replace(
        mining_cell=jnp.where(on_block & ~finished, aim.cell, -1).astype(jnp.int32),
        mining_progress=jnp.where(finished, 0.0, progress),
    )
    return agent, finished


def boxes_overlap(lo_a, hi_a, lo_b, hi_b) -> jax.Array:
    """Whether boxes overlap with positive volume (touching faces do not count)."""
    eps = 1e-4
    return jnp.all((lo_a < hi_b - eps) & (lo_b < hi_a - eps), axis=-1)


def placement(
    grid: jax.Array, agent: Agent, aim: Aim, want: jax.Array, agent_box, mob_boxes, mob_alive
) -> tuple[jax.Array, jax.Array]:
    """Where the selected block would go (flat index) and whether placing it is legal: against the
    aimed face, into air inside the grid, overlapping neither the agent nor a live mob. A door
    (`const.DOOR_HEIGHT` cells) also needs air above and a solid block below; being passable, it
    may overlap bodies (as MC allows for blocks without a collision box)."""
    target = unflat_index(grid, jnp.maximum(aim.cell, 0)) + take(const.FACE_NORMALS, aim.face)
    up = jnp.asarray([0, 1, 0], jnp.int32)
    here, above, below = block_at(grid, jnp.stack([target, target + up, target - up]))  # 1 gather
    lo = target.astype(jnp.float32)
    hi = lo + 1.0
    item = agent.selected
    passable = ~take(const.SOLID, item)  # item ids are their blocks' ids
    free_space = passable | ~boxes_overlap(lo, hi, agent_box[0], agent_box[1])
    mobs_clear = passable | ~jnp.any(
        mob_alive & boxes_overlap(lo[None], hi[None], mob_boxes[0], mob_boxes[1])
    )
    door_fits = (item != const.Item.DOOR) | (
        (above == const.Block.AIR) & (target[1] + 1 < grid.shape[1]) & take(const.SOLID, below)
    )
    ok = (
        want
        & (aim.cell >= 0)
        & (aim.face > 0)
        & in_bounds(grid, target)
        & (here == const.Block.AIR)
        & take(const.PLACEABLE, item)
        & (agent.inventory[item] >= 1)
        & free_space
        & mobs_clear
        & door_fits
    )
    return flat_index(grid, target), ok


def door_half(
    grid: jax.Array, aim: Aim, mined: jax.Array, place_index: jax.Array, placed_door: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The second cell a door write touches: (flat index, block, do). Placing a door fills the cell
    above the placed one; mining either half of a door clears the other (a DOOR cell with a DOOR
    below it is an upper half). Both halves are passable, so no solid-column bit changes."""
    _, Y, Z = grid.shape
    cell = unflat_index(grid, jnp.maximum(aim.cell, 0))
    up = jnp.asarray([0, 1, 0], jnp.int32)
    below, above = block_at(grid, jnp.stack([cell - up, cell + up]))  # one gather
    lower_is_door = (below == const.Block.DOOR) & (cell[1] > 0)
    other = jnp.where(lower_is_door, aim.cell - Z, aim.cell + Z)
    other_is_door = lower_is_door | ((above == const.Block.DOOR) & (cell[1] + 1 < Y))
    mine_other = mined & (aim.block == const.Block.DOOR) & other_is_door
    index = jnp.where(mined, other, place_index + Z)
    value = jnp.where(mined, const.Block.AIR, const.Block.DOOR).astype(jnp.int32)
    # fenced: computed once per world, not again for each blueprint cell and scatter operand
    return fence(index), fence(value), fence(mine_other | (placed_door & ~mined))


def spawn_drop(
    drops: Drops, inventory: jax.Array, do: jax.Array, item: jax.Array, where: jax.Array
) -> tuple[Drops, jax.Array]:
    """Drop `item` at point `where` into the first free slot; when every slot is full the item goes
    straight into the inventory, so a mined block always becomes exactly one item."""
    do = fence(do)  # once per world: else the mining chain behind it re-runs per slot and axis
    free = ~drops.alive
    slot = jnp.argmax(free)
    has_room = free[slot]
    put = do & has_room & (jnp.arange(free.shape[0]) == slot)
    direct = do & ~has_room
    inventory = inventory.at[item].add(jnp.where(direct, 1, 0))
    drops = Drops(
        alive=drops.alive | put,
        pos=jnp.where(put[:, None], where, drops.pos),
        item=jnp.where(put, item, drops.item),
        age=jnp.where(put, 0, drops.age),
    )
    return drops, inventory


def update_drops(
    columns: jax.Array, height: int, drops: Drops, agent: Agent
) -> tuple[Drops, Agent]:
    """Drops fall onto the block below (the world's solid columns, `height`: the grid's Y);
    picked up once old enough and inside MC's pick-up box."""
    x, y, z = (jnp.floor(drops.pos[:, a] - (0.3 if a == 1 else 0.0)).astype(jnp.int32)
               for a in range(3))
    resting = solid_in_columns(columns, height, x, y, z)  # on the block below
    pos = drops.pos.at[:, 1].add(jnp.where(resting | ~drops.alive, 0.0, -const.ITEM_FALL_SPEED))
    rel = pos - agent.pos[None, :]
    near = (
        (jnp.abs(rel[:, 0]) < const.PICKUP_REACH_XZ)
        & (jnp.abs(rel[:, 2]) < const.PICKUP_REACH_XZ)
        & (rel[:, 1] > -const.PICKUP_REACH_Y)
        & (rel[:, 1] < const.AGENT_HEIGHT + const.PICKUP_REACH_Y)
    )
    picked = drops.alive & near & (drops.age >= const.PICKUP_DELAY) & (agent.health > 0)
    counts = jnp.zeros_like(agent.inventory).at[drops.item].add(picked.astype(jnp.int32))
    drops = drops.replace(pos=pos, alive=drops.alive & ~picked, age=drops.age + 1)
    return drops, agent.replace(inventory=agent.inventory + counts)

"""Crafting tables, mining into exactly one item, placing with exactly one item."""

import jax
import jax.numpy as jnp
import numpy as np
from _worlds import scenario

import sims
from sims import commands
from sims import constants as const
from sims.crafting import craft
from sims.grid import unflat_index

STEP = jax.jit(sims.step)


def test_recipes_conserve_items_by_their_tables():
    rng = np.random.default_rng(0)
    inv = jnp.asarray(rng.integers(0, 8, (200, const.N_ITEMS)), jnp.int32)
    recipes = jnp.asarray(rng.integers(-1, const.N_RECIPES + 1, 200), jnp.int32)
    out, ok = jax.vmap(craft)(inv, recipes)
    for i in range(200):
        r = int(recipes[i])
        need = np.asarray(const.RECIPE_IN[r]) if 0 <= r < const.N_RECIPES else None
        can = need is not None and (np.asarray(inv[i]) >= need).all()
        assert bool(ok[i]) == can
        want = np.asarray(inv[i]) + (np.asarray(const.RECIPE_OUT[r]) - need if can else 0)
        np.testing.assert_array_equal(np.asarray(out[i]), want)
    assert (np.asarray(out) >= 0).all()


def test_door_takes_two_crafting_steps_from_logs():
    inv = jnp.zeros(const.N_ITEMS, jnp.int32).at[const.Item.LOG].set(2)
    inv, ok1 = craft(inv, const.Recipe.PLANKS)
    inv, ok2 = craft(inv, const.Recipe.PLANKS)
    assert bool(ok1 & ok2) and int(inv[const.Item.PLANKS]) == 8
    inv, ok3 = craft(inv, const.Recipe.DOOR)
    assert bool(ok3) and int(inv[const.Item.DOOR]) == 3 and int(inv[const.Item.PLANKS]) == 2
    _, ok4 = craft(inv, const.Recipe.DOOR)
    assert not bool(ok4)


def _house(**kw):
    params, static = scenario("house_building", **kw)
    return sims.reset(jax.random.key(0), params, static), params


def _count(world, item):
    grid_blocks = int(jnp.sum(world.grid == item))
    drops = int(jnp.sum(world.drops.alive & (world.drops.item == item)))
    return grid_blocks, drops, int(world.agent.inventory[item])


def test_mining_dirt_gives_exactly_one_item_and_placing_uses_exactly_one():
    world, params = _house()
    # look straight down at the grass under the feet
    w = STEP(world, commands.make(pitch=90.0), params)
    w = STEP(w, commands.make(pitch=90.0), params)
    w = STEP(w, commands.make(pitch=90.0), params)
    assert int(w.aim.block) == const.Block.GRASS
    cell = int(w.aim.cell)
    for _ in range(int(const.HARDNESS_TICKS[const.Block.GRASS]) + 1):
        w = STEP(w, commands.start_attack(), params)
        if int(w.grid.reshape(-1)[cell]) == 0:
            break
    assert int(w.grid.reshape(-1)[cell]) == const.Block.AIR
    w = STEP(w, commands.stop_attack(), params)
    for _ in range(30):  # fall into the hole, the drop falls too and is picked up
        w = STEP(w, commands.noop(), params)
    assert int(w.agent.inventory[const.Item.DIRT]) == 1
    assert not bool(jnp.any(w.drops.alive))
    # placing: select dirt, jump, look down, place under the feet as the thesis's tree does
    w = STEP(w, commands.select(const.Item.DIRT), params)
    placed_at = None
    for i in range(12):
        cmd = commands.make(jump=(i == 0), pitch=90.0, place=(i >= 3))
        before = int(w.agent.inventory[const.Item.DIRT])
        w = STEP(w, cmd, params)
        if bool(w.events.placed):
            placed_at = np.asarray(unflat_index(w.grid, w.aim.cell))
            assert int(w.agent.inventory[const.Item.DIRT]) == before - 1
            break
    assert placed_at is not None
    assert int(w.agent.inventory[const.Item.DIRT]) == 0


def test_placing_inside_the_agent_is_refused():
    world, params = _house()
    inv = world.agent.inventory.at[const.Item.PLANKS].set(5)
    w = world.replace(
        agent=world.agent.replace(inventory=inv, selected=jnp.int32(const.Item.PLANKS))
    )
    for _ in range(3):
        w = STEP(w, commands.make(pitch=90.0), params)
    w = STEP(w, commands.place(), params)  # the face above the floor block is the agent's own cell
    assert not bool(w.events.placed)
    assert int(w.agent.inventory[const.Item.PLANKS]) == 5


def test_random_house_play_conserves_mined_and_placed_items():
    params, static = scenario("house_building")
    world = sims.reset(jax.random.key(3), params, static)
    inv = world.agent.inventory.at[const.Item.PLANKS].set(6)
    w = world.replace(agent=world.agent.replace(inventory=inv))
    rng = np.random.default_rng(1)
    for _ in range(150):
        cmd = commands.make(
            forward=int(rng.integers(-1, 2)),
            attack=int(rng.integers(0, 2)),
            turn=float(rng.uniform(-40, 40)),
            pitch=float(rng.uniform(-20, 30)),
            place=bool(rng.random() < 0.3),
            jump=bool(rng.random() < 0.1),
            select=int(rng.choice([const.Item.PLANKS, const.Item.DIRT])),
        )
        before = w
        w = STEP(w, cmd, params)
        for item in (const.Item.DIRT, const.Item.PLANKS, const.Item.LOG):
            g0, d0, i0 = _count(before, item)
            g1, d1, i1 = _count(w, item)
            mined_source = bool(w.events.mined) and int(before.aim.block) == const.Block.GRASS
            if item == const.Item.DIRT and mined_source:
                continue  # grass turns into a dirt item
            assert d1 + i1 - (d0 + i0) == g0 - g1, (item, g0, g1, d0, d1, i0, i1)
        assert (np.asarray(w.agent.inventory) >= 0).all()

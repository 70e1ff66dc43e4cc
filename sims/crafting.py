"""Crafting as table look-ups: a recipe runs once when its inputs are in the inventory."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sims import constants as const


def can_craft(inventory: jax.Array, recipe: jax.Array) -> jax.Array:
    """Whether `recipe` (an id, -1 or out of range: no) can run with this inventory."""
    valid = (recipe >= 0) & (recipe < const.N_RECIPES)
    needs = const.RECIPE_IN[jnp.clip(recipe, 0, const.N_RECIPES - 1)]
    return valid & jnp.all(inventory >= needs)


def craft(inventory: jax.Array, recipe: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The inventory after running `recipe` once where possible, and whether it ran."""
    ok = can_craft(inventory, recipe)
    r = jnp.clip(recipe, 0, const.N_RECIPES - 1)
    change = const.RECIPE_OUT[r] - const.RECIPE_IN[r]
    return inventory + jnp.where(ok, change, 0), ok

"""sims: a pure-JAX voxel/combat world standing in for Minecraft/Malmö, thousands of worlds at once.

params, static = sims.make_scenario("skeleton_arena")
world = sims.reset(key, params, static)
obs = sims.observe(world, params)
world = sims.step(world, sims.commands.target_enemy(), params)
"""

from sims import commands, constants, registration  # registration: gymnasium ids
from sims.checked import CommandError
from sims.observe import OBS_KEYS, observe
from sims.pool import make_pool, reset_done
from sims.scenarios import SCENARIOS, ScenarioError, make_scenario, reset, with_grid
from sims.state import Params, StaticParams, World
from sims.step import checked_step, step

__all__ = [
    "CommandError",
    "OBS_KEYS",
    "SCENARIOS",
    "Params",
    "ScenarioError",
    "StaticParams",
    "World",
    "checked_step",
    "commands",
    "constants",
    "make_pool",
    "make_scenario",
    "registration",
    "observe",
    "reset",
    "reset_done",
    "step",
    "with_grid",
]

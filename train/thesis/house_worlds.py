"""The worlds of Experiment 4: the house_building scenario with the house observation, and the
training worlds whose missions start part-way through the house.

Evaluation missions start from nothing (no logs, no block placed). A training mission that did
too would spend the whole quick budget gathering: the Targeting node would meet its first
face thousands of ticks in, and roof blocks never. `StagedHouseWorlds` starts each training
mission at a random stage of the house (`sims.house.built_up_to`) holding a random number of
logs, so every part of the plan (gathering, crafting, walls, roof) is practised from the first
update; the missions are shorter (`TRAIN_TIME_LIMIT`) so the stages keep changing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax

import sims
from sims.constants import Item
from sims.house import built_up_to
from sims.house import observe as house_observe
from train.envs.worlds import Pool, SimWorlds
from train.thesis.budgets import ExperimentError

HOUSES = ("walls", "roof")

TRAIN_TIME_LIMIT = 1500
"""Ticks of a training mission (evaluation missions keep the scenario's limit)."""

MAX_START_LOGS = 16
"""Training missions start with 0..MAX_START_LOGS logs (16 logs craft the roofed house)."""


def scenario_overrides(house: str, **overrides: Any) -> dict[str, Any]:
    if house not in HOUSES:
        raise ExperimentError(f"house must be one of {HOUSES}, got {house!r}")
    return {"roof": house == "roof", **overrides}


def worlds(house: str = "roof", **overrides: Any) -> SimWorlds:
    """The house_building scenario (random layouts) with the house's observation."""
    return SimWorlds("house_building", scenario_overrides(house, **overrides),
                     observe=house_observe)


@dataclass(frozen=True, eq=False)
class StagedHouseWorlds(SimWorlds):
    """`worlds(house)` whose missions start at a random stage: the first k blueprint blocks
    placed (k uniform below the house's size) and `0..max_logs` logs held."""

    max_logs: int = MAX_START_LOGS

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.max_logs, bool) or not isinstance(self.max_logs, int) \
                or self.max_logs < 0:
            raise ExperimentError(f"StagedHouseWorlds.max_logs must be an int >= 0, got "
                                  f"{self.max_logs!r}")

    def stage(self, key: jax.Array, world: Any, params: Any = None) -> Any:
        """One world moved to a random stage of its house."""
        params = self.params if params is None else params
        k_blocks, k_logs = jax.random.split(key)
        n = params.blueprint_cells.shape[0]
        world = built_up_to(world, params, jax.random.randint(k_blocks, (), 0, n))
        logs = jax.random.randint(k_logs, (), 0, self.max_logs + 1)
        inventory = world.agent.inventory.at[Item.LOG].add(logs)
        return world.replace(agent=world.agent.replace(inventory=inventory))

    def reset(self, key: jax.Array, params: Any = None) -> tuple[dict, Any]:
        params = self.params if params is None else params
        k_world, k_stage = jax.random.split(key)
        world = self.stage(k_stage, sims.reset(k_world, params, self.static), params)
        return self.observation(world, params), world

    def make_pool(self, key: jax.Array, size: int, chunk: int = 64) -> Pool:
        k_pool, k_stage = jax.random.split(key)
        worlds = sims.make_pool(k_pool, self.params, self.static, size, chunk)
        staged = jax.vmap(self.stage)(jax.random.split(k_stage, size), worlds)
        return Pool(jax.vmap(self.observation, in_axes=(0, None))(staged, self.params), staged)


def training_worlds(house: str = "roof", max_logs: int = MAX_START_LOGS,
                    time_limit: int = TRAIN_TIME_LIMIT, **overrides: Any) -> StagedHouseWorlds:
    """The worlds the learned tree trains in (see the module docstring)."""
    return StagedHouseWorlds("house_building",
                             scenario_overrides(house, time_limit=time_limit, **overrides),
                             observe=house_observe, max_logs=max_logs)


__all__ = ["HOUSES", "MAX_START_LOGS", "TRAIN_TIME_LIMIT", "StagedHouseWorlds",
           "scenario_overrides", "training_worlds", "worlds"]

"""The scenarios as gymnasium environments: `gymnasium.make("jaxbt/SkeletonArena-v0")` gives
one world (sims.adapters.SimGymEnv, render_mode "rgb_array" available) and
`gymnasium.make_vec(..., num_envs=N, vectorization_mode="vector_entry_point")` the batched
SimVectorEnv. Registered when `sims` is imported; nothing is built until an env is made.
"""

from __future__ import annotations

import gymnasium

from sims.scenarios import SCENARIOS

NAMESPACE = "jaxbt"


def env_id(scenario: str) -> str:
    """The gymnasium id of a scenario: 'skeleton_arena' -> 'jaxbt/SkeletonArena-v0'."""
    return f"{NAMESPACE}/{''.join(w.capitalize() for w in scenario.split('_'))}-v0"


def register_envs() -> list[str]:
    """Register every scenario with gymnasium (once); returns the ids."""
    ids = []
    for scenario in SCENARIOS:
        name = env_id(scenario)
        if name not in gymnasium.registry:
            gymnasium.register(
                id=name,
                entry_point="sims.adapters:SimGymEnv",
                vector_entry_point="sims.adapters:SimVectorEnv",
                kwargs={"env": scenario},
            )
        ids.append(name)
    return ids


ENV_IDS = register_envs()

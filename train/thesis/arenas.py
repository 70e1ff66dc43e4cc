"""The experiments' worlds: the simulator's scenarios with Experiment 1's overrides.

- `exp1_worlds()`: `skeleton_arena` (Experiment 1);
- `exp2_worlds()`: `obstacle_arena` (Experiment 2);
- `exp3_worlds(type_weights)`: `mob_rotation`, missions drawn by enemy type (Experiment 3).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from train.envs.typed import TypedWorlds
from train.envs.worlds import SimWorlds

EXP1_OVERRIDES: dict[str, Any] = {
    "attack_reach": 3.5,
    "skeleton_near": 2.5,
    "knockback": 0.1,
    "skeleton_shoot_interval": 120,
}
"""`skeleton_arena` parameters changed for Experiment 1, so that Figure 13 wins as it did in the
thesis (Table 3: Manual kills the skeleton in every mission). With the simulator's defaults no
tree we tried can (benchmark report): the skeleton backs off nearer than a hit reaches from the eye
(so `enemy in range?` rarely means a hit can land), each hit knocks it out of reach, a held
attack deals a fraction of a full hit, and its arrows keep landing on the strafing agent, so
Figure 13 dies long before the skeleton does. Here a hit reaches the thesis's range (3.5), the
skeleton stops backing off at the thesis's safe distance (2.5), knock-back is a quarter and the
skeleton shoots every 6 s. The attack cool-down is Minecraft's: a held attack still deals a
fraction of a released-then-pressed one, which is what `stop attack` lets a learner exploit.
`overrides={}` runs the simulator's own arena."""


def exp1_worlds(overrides: Mapping[str, Any] | None = None) -> SimWorlds:
    """Experiment 1's worlds: `skeleton_arena` with `EXP1_OVERRIDES` (or the given ones)."""
    return SimWorlds("skeleton_arena", dict(EXP1_OVERRIDES if overrides is None else overrides))


def exp2_worlds(**overrides: Any) -> SimWorlds:
    """`obstacle_arena` with Experiment 1's overrides (and `overrides`, e.g. a shorter
    `time_limit` for a notebook's tiny run)."""
    return SimWorlds("obstacle_arena", {**EXP1_OVERRIDES, **overrides})


def exp3_worlds(type_weights: Sequence[float] = (), **overrides: Any) -> TypedWorlds:
    """`mob_rotation` with Experiment 1's overrides (and `overrides`), missions drawn with
    `type_weights` (uniform when empty)."""
    return TypedWorlds("mob_rotation", {**EXP1_OVERRIDES, **overrides},
                       type_weights=tuple(type_weights))


__all__ = ["EXP1_OVERRIDES", "exp1_worlds", "exp2_worlds", "exp3_worlds"]

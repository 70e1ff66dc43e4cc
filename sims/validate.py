"""Per-field rules for scenario parameters, checked when a scenario is made (`make_scenario`).

Every field of `Params` and `StaticParams` is checked generically: numbers must be finite,
fields whose default is an int must hold integers, fields whose default is a bool must hold
booleans. `PARAM_RULES` / `STATIC_RULES` add a range per field (a field without a rule, e.g. a
new one, still gets the generic checks); `CROSS_RULES` relate pairs of fields. A failure raises
`ScenarioError` naming the scenario, the field and the value.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from sims import constants as const
from sims.physics import MAX_STEP
from sims.state import Params, StaticParams


class ScenarioError(ValueError):
    """A scenario's parameters cannot work (raised when it is built)."""


@dataclasses.dataclass(frozen=True)
class Rule:
    """Allowed values of one field: lo <= v <= hi (strict where `*_open`), and why."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    why: str = ""

    def holds(self, v: np.ndarray) -> bool:
        """Whether every element of `v` lies in the range."""
        lo_ok = v > self.lo if self.lo_open else v >= self.lo
        hi_ok = v < self.hi if self.hi_open else v <= self.hi
        return bool(np.all(lo_ok & hi_ok))

    def describe(self) -> str:
        """The range as text, e.g. '0 < v <= 20'."""
        parts = []
        if self.lo > -math.inf:
            parts.append(f"{self.lo:g} {'<' if self.lo_open else '<='} ")
        parts.append("v")
        if self.hi < math.inf:
            parts.append(f" {'<' if self.hi_open else '<='} {self.hi:g}")
        text = "".join(parts)
        return f"{text} ({self.why})" if self.why else text


_NONNEG = Rule(0.0)
_POS = Rule(0.0, lo_open=True)
_STEP = Rule(0.0, MAX_STEP, why="physics moves a body at most MAX_STEP blocks a tick")
_COUNT = Rule(1.0, why="a pool or a count of ticks needs at least one")

PARAM_RULES: dict[str, Rule] = {
    "walk_speed": _STEP,
    "sneak_speed": _STEP,
    "gravity": _NONNEG,
    "jump_velocity": Rule(0.0, 1.0, hi_open=True, why="a vertical move must stay below a block"),
    "turn_limit": Rule(0.0, 180.0, why="degrees a tick"),
    "reach": _POS,
    "attack_reach": _NONNEG,
    "attack_cooldown": Rule(0.0, lo_open=True, why="the attack strength divides by it"),
    "attack_damage": _NONNEG,
    "knockback": _STEP,
    "invulnerable_ticks": _NONNEG,
    "agent_max_health": _POS,
    "observe_range": _NONNEG,
    "mob_health": _POS,
    "mob_armor": Rule(0.0, 1.0 / const.ARMOR_REDUCTION, why="armour removes at most all damage"),
    "mob_speed": _STEP,
    "mob_knockback_scale": _NONNEG,
    "skeleton_near": _NONNEG,
    "skeleton_far": _NONNEG,
    "skeleton_shoot_range": _NONNEG,
    "skeleton_shoot_interval": Rule(0.0, why="a skeleton shoots every interval + 1 ticks"),
    "arrow_speed": _POS,
    "arrow_inaccuracy": _NONNEG,
    "arrow_damage_min": _NONNEG,
    "arrow_damage_max": _NONNEG,
    "zombie_reach": _NONNEG,
    "zombie_damage": _NONNEG,
    "zombie_attack_interval": _NONNEG,
    "creeper_fuse": _COUNT,
    "creeper_ignite_range": _NONNEG,
    "creeper_cancel_range": _NONNEG,
    "explosion_power": _POS,
    "enemy_distance": _NONNEG,
    "spawn_jitter": _NONNEG,
    "time_limit": _COUNT,
    "mob_type": Rule(-1.0, const.N_MOB_TYPES - 1, why="-1 (rotation) or a MobType"),
    "blueprint_cells": Rule(-1.0, why="flat grid indices, -1 padding"),
    "blueprint_blocks": Rule(0.0, const.N_BLOCKS - 1, why="block ids"),
}
"""Params field -> its allowed range (applied to every element of array-valued fields)."""

STATIC_RULES: dict[str, Rule] = {
    "arena_size": _COUNT,
    "n_mobs": _COUNT,
    "n_arrows": _COUNT,
    "n_drops": _COUNT,
    "n_mob_types": Rule(1.0, const.N_MOB_TYPES, why="MobTypes in rotation"),
    "n_obstacles": _NONNEG,
    "n_trees": _NONNEG,
}
"""StaticParams field -> its allowed range (grid_shape, blueprint, start_items: see below)."""

CROSS_RULES: tuple[tuple[str, str, str], ...] = (
    ("skeleton_near", "skeleton_far", "a skeleton backs off nearer than it approaches"),
    ("arrow_damage_min", "arrow_damage_max", "the damage range"),
    ("creeper_ignite_range", "creeper_cancel_range", "a creeper cancels farther than it ignites"),
)
"""(low field, high field, why): Params pairs that must satisfy low <= high elementwise."""

MAX_GRID_HEIGHT = 32  # the solid-column masks hold one uint32 bit per cell (sims.grid)


def _fail(name: str, field: str, value: Any, why: str) -> ScenarioError:
    return ScenarioError(f"{name}: {field}={_show(value)} {why}")


def _show(value: Any) -> str:
    a = np.asarray(value)
    return repr(value) if a.size <= 4 else f"array{list(a.shape)}"


def _numbers(name: str, field: str, value: Any, default: Any) -> np.ndarray:
    """`value` as a numpy array after the generic checks the field's default implies."""
    try:
        a = np.asarray(value)
    except Exception as err:  # ragged sequences and other non-arrays
        raise _fail(name, field, value, f"is not a number or an array of numbers ({err})") from err
    if a.dtype == object or a.dtype.kind not in "biuf":
        raise _fail(name, field, value, f"is not a number (dtype {a.dtype})")
    if isinstance(default, tuple) and default:
        default = default[0]
    if isinstance(default, bool):
        if a.dtype.kind != "b" and not np.all((a == 0) | (a == 1)):
            raise _fail(name, field, value, "must be a bool")
        return a
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise _fail(name, field, value, "must be finite")
    if isinstance(default, int) and a.dtype.kind == "f" and not np.all(a == np.round(a)):
        raise _fail(name, field, value, "must be an integer")
    if isinstance(default, int) and a.size and np.any(np.abs(a) > np.iinfo(np.int32).max):
        raise _fail(name, field, value, "does not fit int32")
    return a


def check_parameters(static: StaticParams, params: Params) -> None:
    """Raise ScenarioError naming the field for any Params or StaticParams value that is not
    finite, has the wrong kind (int, bool) or lies outside its rule's range."""
    name = static.scenario
    values: dict[str, np.ndarray] = {}
    for f in dataclasses.fields(Params):
        v = getattr(params, f.name)
        a = _numbers(name, f.name, v, f.default)
        values[f.name] = a
        rule = PARAM_RULES.get(f.name)
        if rule is not None and a.dtype.kind != "b" and not rule.holds(a):
            raise _fail(name, f.name, v, f"is out of range: needs {rule.describe()}")
    for lo, hi, why in CROSS_RULES:
        if lo in values and hi in values and not np.all(values[lo] <= values[hi]):
            raise ScenarioError(
                f"{name}: {lo}={_show(getattr(params, lo))} exceeds "
                f"{hi}={_show(getattr(params, hi))} ({why})"
            )
    _check_static(static)


def _check_static(static: StaticParams) -> None:
    name = static.scenario
    shape = static.grid_shape
    if (
        not isinstance(shape, tuple)
        or len(shape) != 3
        or not all(isinstance(s, (int, np.integer)) and not isinstance(s, bool) for s in shape)
    ):
        raise _fail(name, "grid_shape", shape, "must be a tuple of three ints (X, Y, Z)")
    if shape[1] > MAX_GRID_HEIGHT:
        raise _fail(
            name, "grid_shape", shape,
            f"is too tall: height {shape[1]} > {MAX_GRID_HEIGHT} (one uint32 bit per cell)",
        )
    for f in dataclasses.fields(StaticParams):
        v = getattr(static, f.name)
        if f.name in ("scenario", "grid_shape", "blueprint", "start_items"):
            continue  # the scenario's name; the rest are checked in sims.scenarios.validate
        if isinstance(f.default, bool):
            if not isinstance(v, (bool, np.bool_)):
                raise _fail(name, f.name, v, "must be a bool")
            continue
        if isinstance(f.default, int):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise _fail(name, f.name, v, "must be an int")
        else:
            try:
                a = np.asarray(v)
            except Exception:  # ragged tuples and other structures: no generic check
                continue
            if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
                raise _fail(name, f.name, v, "must be finite")
            if a.dtype.kind not in "biuf":
                continue
        rule = STATIC_RULES.get(f.name)
        if rule is not None and not rule.holds(np.asarray(v)):
            raise _fail(name, f.name, v, f"is out of range: needs {rule.describe()}")

"""Bad input to the simulator: scenario parameters refused by name when the scenario is made,
commands checked by name and neutralised in `sims.step(..., checked=True)`."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sims
from sims import commands
from sims.state import Params
from sims.validate import PARAM_RULES, ScenarioError

NAN, INF = float("nan"), float("inf")


# ---------------------------------------------------------------- scenario parameters


@pytest.mark.parametrize(
    ("field", "value", "why"),
    [
        ("spawn_jitter", NAN, "must be finite"),
        ("enemy_distance", NAN, "must be finite"),
        ("walk_speed", INF, "must be finite"),
        ("skeleton_shoot_interval", -1, "out of range"),
        ("time_limit", -5, "out of range"),
        ("time_limit", 0, "out of range"),
        ("time_limit", 10.5, "must be an integer"),
        ("agent_max_health", -1.0, "out of range"),
        ("agent_max_health", 0.0, "out of range"),
        ("mob_health", (20.0, -1.0, 20.0), "out of range"),
        ("mob_speed", (0.1, NAN, 0.1), "must be finite"),
        ("attack_cooldown", 0.0, "out of range"),
        ("jump_velocity", 1.5, "out of range"),
        ("invulnerable_ticks", -2, "out of range"),
        ("creeper_fuse", 0, "out of range"),
        ("mob_type", -3, "out of range"),
        ("ends_on_enemy_death", 2, "must be a bool"),
        ("n_drops", 0, "out of range"),
        ("n_mobs", -1, "out of range"),
        ("n_obstacles", -4, "out of range"),
        ("n_trees", 2.5, "must be an int"),
        ("walls", "yes", "must be a bool"),
        ("grid_shape", (24, 40, 24), "too tall"),
        ("grid_shape", (24, 8.0, 24), "three ints"),
    ],
)
def test_bad_parameters_are_refused_naming_the_field(field, value, why) -> None:
    with pytest.raises(ScenarioError, match=rf"skeleton_arena: {field}=.*{why}"):
        sims.make_scenario("skeleton_arena", **{field: value})


def test_related_fields_are_checked_together() -> None:
    with pytest.raises(ScenarioError, match="skeleton_near=9.0 exceeds skeleton_far=8.0"):
        sims.make_scenario("skeleton_arena", skeleton_near=9.0)
    with pytest.raises(ScenarioError, match="arrow_damage_min=5.0 exceeds arrow_damage_max"):
        sims.make_scenario("skeleton_arena", arrow_damage_min=5.0)


def test_batched_parameters_are_checked_elementwise() -> None:
    jitter = np.asarray([0.5, 1.0, np.nan], np.float32)
    with pytest.raises(ScenarioError, match="spawn_jitter=.*must be finite"):
        sims.make_scenario("skeleton_arena", spawn_jitter=jitter)
    params, _ = sims.make_scenario("skeleton_arena", time_limit=np.asarray([100, 200]))
    assert params.time_limit.tolist() == [100, 200]


def test_every_scenario_passes_its_own_rules_and_every_field_is_checked() -> None:
    for name in sims.SCENARIOS:
        sims.make_scenario(name)
    for f in dataclasses.fields(Params):  # a NaN in any float field is refused by name
        default = f.default[0] if isinstance(f.default, tuple) else f.default
        if isinstance(default, bool) or f.name.startswith("blueprint"):
            continue
        value = tuple(NAN for _ in f.default) if isinstance(f.default, tuple) else NAN
        with pytest.raises(ScenarioError, match=rf"{f.name}=.*(finite|integer)"):
            sims.make_scenario("skeleton_arena", **{f.name: value})
    assert set(PARAM_RULES) <= {f.name for f in dataclasses.fields(Params)}  # no stale rules


def test_the_repro_parameters_no_longer_reach_reset() -> None:
    """The issue's repros: each is now refused before any world is generated."""
    for kw in (dict(spawn_jitter=NAN), dict(enemy_distance=NAN), dict(skeleton_shoot_interval=-1),
               dict(time_limit=-1), dict(agent_max_health=-20.0), dict(grid_shape=(24, 33, 24))):
        with pytest.raises(ScenarioError, match=next(iter(kw))):
            sims.make_scenario("skeleton_arena", **kw)


# ---------------------------------------------------------------- commands


@pytest.fixture(scope="module")
def arena():
    params, static = sims.make_scenario("skeleton_arena")
    world = jax.jit(lambda k: sims.reset(k, params, static))(jax.random.key(0))
    return world, params


def test_checked_step_refuses_missing_and_unknown_fields_by_name(arena) -> None:
    world, params = arena
    cmd = commands.noop()
    del cmd["turn"]
    with pytest.raises(sims.CommandError, match=r"missing \['turn'\]"):
        sims.step(world, cmd, params, checked=True)
    cmd = {**commands.noop(), "fly": jnp.bool_(True)}
    with pytest.raises(sims.CommandError, match=r"unknown \['fly'\]"):
        jax.jit(sims.checked_step)(world, cmd, params)
    cmd = {**commands.noop(), "turn": jnp.zeros(3)}
    with pytest.raises(sims.CommandError, match="'turn' must be a scalar"):
        sims.checked_step(world, cmd, params)
    with pytest.raises(sims.CommandError, match="must be a dict"):
        sims.checked_step(world, [1, 2], params)


@pytest.mark.parametrize("bad", [NAN, INF, -INF])
def test_checked_step_neutralises_non_finite_turn_and_pitch(arena, bad) -> None:
    world, params = arena
    step = jax.jit(sims.checked_step)
    cmd = commands.make(turn=bad, pitch=bad, forward=1)
    out = step(world, cmd, params)
    for _ in range(5):
        out = step(out, cmd, params)
    assert np.isfinite(np.asarray(out.agent.pos)).all()
    assert np.isfinite(float(out.agent.yaw)) and np.isfinite(float(out.agent.pitch))
    lim = float(params.turn_limit)
    first = step(world, cmd, params)
    turned = float(sims.physics.wrap_degrees(first.agent.yaw - world.agent.yaw))
    if math.isnan(bad):
        assert turned == pytest.approx(0.0, abs=1e-4)  # NaN: no change
    else:
        assert turned == pytest.approx(math.copysign(lim, bad), abs=1e-3)  # inf: clipped


def test_checked_step_equals_the_fast_step_on_good_commands(arena) -> None:
    world, params = arena
    keys = jax.random.split(jax.random.key(3), 16)
    for k in keys:
        cmd = commands.make(
            forward=int(jax.random.randint(k, (), -2, 2)), turn=float(jax.random.normal(k) * 20),
            jump=bool(jax.random.bernoulli(k)), attack=1)
        a = jax.jit(sims.step)(world, cmd, params)
        b = jax.jit(sims.checked_step)(world, cmd, params)
        same = jax.tree.map(lambda x, y: bool(jnp.all(x == y)), a.replace(key=0), b.replace(key=0))
        assert all(jax.tree.leaves(same))
        world = a


def test_checked_command_casts_and_neutralises_int_fields() -> None:
    cmd = {**commands.noop(), "forward": jnp.float32(NAN), "select": jnp.float32(3.0)}
    out = sims.checked.check_command(cmd)
    assert out["forward"].dtype == jnp.int32 and int(out["forward"]) == commands.KEEP
    assert int(out["select"]) == 3

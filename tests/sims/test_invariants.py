"""Simulator invariants under random commands, in every scenario (vmap + jit + lax.scan).

After every world-step: the agent's box overlaps no solid cell, health lies in
[0, agent_max_health], the inventory is never negative, every position, velocity and angle is
finite, no observation holds a NaN, and the solid-column masks match the grid.

"Inside a solid block" uses the simulator's own geometry (sims.physics): the agent is the box
[pos - (w, 0, w), pos + (w, AGENT_HEIGHT, w)] with w = AGENT_HALF_WIDTH; it is inside a block
when it overlaps a solid cell (sims.grid.solid_at: outside the grid's sides and below its
floor is solid, above its top is air) by more than the physics' touching tolerance (1e-4).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sims
from sims import commands
from sims import constants as const
from sims.grid import solid_at, solid_columns

TOUCH = 1e-4  # sims.physics._EPS: a box edge merely touching a cell does not overlap it
INVARIANTS = ("inside_block", "health", "inventory", "finite", "obs_nan", "columns")
TIME_LIMIT = 100  # short missions, so the fuzz also runs through resets from the pool
ACTIVITY = ("placed", "mined", "hurt", "mission_over")  # events counted over a fuzz run
START_ITEMS = ((int(const.Item.DIRT), 40), (int(const.Item.PLANKS), 40), (int(const.Item.LOG), 8))


def random_command(key: jax.Array, wild: bool = False) -> commands.Command:
    """A random command over every field; `wild` also puts NaN and +-inf into turn and pitch."""
    k = jax.random.split(key, 16)
    c = commands.noop()
    # Settings persist (most ticks KEEP), often stopped, and turns are rare: the agent stays on
    # one block long enough to mine it. -3 and 2 are out of range (clipped by the step).
    change = jax.random.bernoulli(k[15], 0.1, (3,))
    values = jnp.asarray([-3, -1, 0, 0, 0, 1, 1, 2], jnp.int32)
    for j, field in enumerate(("forward", "strafe", "attack")):
        drawn = values[jax.random.randint(k[j], (), 0, values.shape[0])]
        c[field] = jnp.where(change[j], drawn, commands.KEEP)
    c["jump"] = jax.random.bernoulli(k[3], 0.03)
    c["slow"] = jax.random.bernoulli(k[4], 0.2)
    turning = jax.random.bernoulli(k[5], 0.05)
    c["turn"] = jnp.where(turning, jax.random.uniform(k[6], (), minval=-90, maxval=90), 0.0)
    c["pitch"] = jnp.where(turning, jax.random.uniform(k[7], (), minval=-40, maxval=90), 0.0)
    c["look_at_enemy"] = jax.random.bernoulli(k[8], 0.05)
    c["turn_to_enemy"] = jax.random.bernoulli(k[9], 0.1)
    c["look_at_target"] = jax.random.bernoulli(k[10], 0.05)
    c["select"] = jax.random.randint(k[11], (), -1, const.N_ITEMS + 1)
    c["craft"] = jnp.where(jax.random.bernoulli(k[12], 0.1),
                           jax.random.randint(k[13], (), -1, const.N_RECIPES + 1), -1)
    c["place"] = jax.random.bernoulli(k[14], 0.05)
    if wild:
        bad = jnp.asarray([jnp.nan, jnp.inf, -jnp.inf, 1e30], jnp.float32)
        pick = jax.random.randint(k[13], (2,), 0, 8)  # 4..7: keep the drawn value
        c["turn"] = jnp.where(pick[0] < 4, bad[pick[0] % 4], c["turn"])
        c["pitch"] = jnp.where(pick[1] < 4, bad[pick[1] % 4], c["pitch"])
    return c


def agent_inside_solid(world: sims.World) -> jax.Array:
    """Whether the agent's box overlaps a solid cell of the grid (the module docstring)."""
    w, h = const.AGENT_HALF_WIDTH, const.AGENT_HEIGHT
    lo = world.agent.pos - jnp.asarray([w, 0.0, w])
    hi = world.agent.pos + jnp.asarray([w, h, w])
    first = jnp.floor(lo + TOUCH).astype(jnp.int32)
    last = jnp.floor(hi - TOUCH).astype(jnp.int32)
    dx, dy, dz = jnp.meshgrid(jnp.arange(2), jnp.arange(3), jnp.arange(2), indexing="ij")
    offs = jnp.stack([dx.ravel(), dy.ravel(), dz.ravel()], -1)
    cells = first[None, :] + offs
    covered = jnp.all(cells <= last[None, :], axis=-1)
    return jnp.any(covered & solid_at(world.grid, cells))


def violations(world: sims.World, params: sims.Params) -> jax.Array:
    """bool[len(INVARIANTS)]: which invariants one world breaks."""
    a = world.agent
    obs = sims.observe(world, params)
    floats = [a.pos, a.vel, a.yaw, a.pitch, a.health, world.mobs.pos, world.mobs.vel,
              world.mobs.health, world.arrows.pos, world.arrows.vel, world.drops.pos]
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in floats]))
    obs_nan = jnp.any(jnp.stack([
        jnp.any(jnp.isnan(v)) for v in obs.values() if jnp.issubdtype(v.dtype, jnp.floating)]))
    return jnp.stack([
        agent_inside_solid(world),
        (a.health < 0) | (a.health > params.agent_max_health) | (a.health > 20.0),
        jnp.any(a.inventory < 0),
        ~finite,
        obs_nan,
        jnp.any(solid_columns(world.grid) != world.columns),
    ])


@functools.cache
def fuzzer(name: str, batch: int, steps: int, wild: bool):
    """A jitted fuzz run: (seed key) -> (per-step violation flags (steps + 1, batch, k), counts
    of ACTIVITY events over the run)."""
    params, static = sims.make_scenario(name, start_items=START_ITEMS, time_limit=TIME_LIMIT)
    step = sims.checked_step if wild else sims.step
    check = jax.vmap(violations, in_axes=(0, None))

    def body(carry, key):
        worlds, pool = carry
        k_cmd, k_reset = jax.random.split(key)
        cmds = jax.vmap(lambda k: random_command(k, wild))(jax.random.split(k_cmd, batch))
        worlds = jax.vmap(step, in_axes=(0, 0, None))(worlds, cmds, params)
        flags = check(worlds, params)
        ev = worlds.events
        activity = jnp.stack([ev.placed.sum(), ev.mined.sum(), (ev.damage_taken > 0).sum(),
                              worlds.mission_over.sum()])
        worlds = sims.reset_done(worlds, pool, k_reset, static.n_mob_types)
        return (worlds, pool), (flags, activity)

    @jax.jit
    def run(key):
        k_pool, k_worlds, k_steps = jax.random.split(key, 3)
        pool = sims.make_pool(k_pool, params, static, 32)
        worlds = jax.vmap(lambda k: sims.reset(k, params, static))(
            jax.random.split(k_worlds, batch))
        first = check(worlds, params)
        (worlds, _), (flags, activity) = jax.lax.scan(
            body, (worlds, pool), jax.random.split(k_steps, steps))
        return jnp.concatenate([first[None], flags]), activity.sum(0)

    return run


def assert_invariants(name: str, batch: int, steps: int, seed: int, wild: bool = False,
                      must_mine: bool = False) -> None:
    """Run the fuzz and fail with the seed, step, world and invariant of the first violation;
    the run must have placed blocks and ended missions, and mined where `must_mine` (house
    building over a long run: a block needs 15+ ticks of attack on it)."""
    flags, activity = fuzzer(name, batch, steps, wild)(jax.random.key(seed))
    flags = np.asarray(flags)
    counts = dict(zip(ACTIVITY, np.asarray(activity).tolist(), strict=True))
    assert counts["placed"] > 0 and counts["mission_over"] > 0, counts
    if must_mine:
        assert counts["mined"] > 0, counts
    if not flags.any():
        return
    t, w, k = (int(i[0]) for i in np.nonzero(flags))
    counts = {inv: int(flags[..., j].sum()) for j, inv in enumerate(INVARIANTS)}
    pytest.fail(
        f"{name}: invariant {INVARIANTS[k]!r} broken first at step {t} (0: after reset) in world "
        f"{w} (seed {seed}, batch {batch}, wild={wild}); world-steps breaking each: {counts}"
    )


IN_SUITE = ("house_building", "skeleton_arena")
"""Scenarios whose short fuzz runs in the default suite (mining, placing and a mob between
them; each costs a step compile); the arenas with obstacles run under --slow."""


@pytest.mark.parametrize("name", [n if n in IN_SUITE else pytest.param(n, marks=pytest.mark.slow)
                                  for n in sorted(sims.SCENARIOS)])
def test_invariants_hold_under_random_commands(name: str) -> None:
    assert_invariants(name, batch=32, steps=150, seed=0)


def test_checked_step_keeps_worlds_finite_under_nan_and_inf_commands() -> None:
    """NaN / inf turn and pitch through `sims.checked_step` (every scenario: the slow test)."""
    assert_invariants("skeleton_arena", batch=16, steps=100, seed=1, wild=True)


def test_the_inside_check_sees_a_buried_agent() -> None:
    """The invariant is not vacuous: standing on the floor is fine, sunk into it is not."""
    params, static = sims.make_scenario("skeleton_arena")
    world = jax.jit(lambda k: sims.reset(k, params, static))(jax.random.key(0))
    inside = jax.jit(lambda w: violations(w, params)[INVARIANTS.index("inside_block")])
    assert not bool(inside(world))  # feet exactly on the floor's top face
    for dy in (-0.01, -0.5, 0.3 - const.AGENT_HEIGHT):
        sunk = world.replace(agent=world.agent.replace(pos=world.agent.pos + jnp.asarray(
            [0.0, dy, 0.0])))
        assert bool(inside(sunk)), dy


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(sims.SCENARIOS))
def test_invariants_hold_over_a_million_world_steps(name: str) -> None:
    """2^20 world-steps per scenario (1024 worlds x 1024 steps), plain and checked/wild."""
    assert_invariants(name, batch=1024, steps=1024, seed=10, must_mine=name == "house_building")
    assert_invariants(name, batch=256, steps=1024, seed=11, wild=True)

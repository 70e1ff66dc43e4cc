"""Melee with the attack cool-down, invulnerability, creeper fuse and explosion, zombie hits."""

import jax
import jax.numpy as jnp
import numpy as np
from _worlds import scenario

import sims
from sims import commands
from sims import constants as const
from sims.combat import apply_damage, cooldown_scale, explosion_damage

STEP = jax.jit(sims.step)


def test_cooldown_curve_is_minecrafts():
    t = jnp.arange(0, 8)
    got = np.asarray(cooldown_scale(t, 5.0))
    p = np.clip((np.arange(8) + 0.5) / 5.0, 0, 1)
    np.testing.assert_allclose(got, 0.2 + 0.8 * p**2, rtol=1e-6)
    assert got[0] < 0.25 and got[5] == 1.0


def test_invulnerability_only_lets_the_excess_through():
    h, hurt, last, dealt = apply_damage(20.0, 0, 0.0, 3.0, 10)
    assert float(h) == 17.0 and int(hurt) == 10 and float(dealt) == 3.0
    h, hurt, last, dealt = apply_damage(h, 5, last, 2.0, 10)
    assert float(dealt) == 0.0 and float(h) == 17.0
    h, hurt, last, dealt = apply_damage(h, 5, last, 5.0, 10)
    assert float(dealt) == 2.0 and float(h) == 15.0 and float(last) == 5.0


def test_explosion_damage_falls_with_distance():
    d = jnp.asarray([0.0, 1.0, 3.0, 5.9, 6.1])
    got = np.asarray(explosion_damage(d, 3.0))
    impact = np.clip(1 - np.asarray(d) / 6.0, 0, None)
    want = np.where(impact > 0, (impact**2 + impact) / 2 * 7 * 6 + 1, 0)
    np.testing.assert_allclose(got, want, rtol=1e-5)
    assert (np.diff(got) < 0).all()


def _duel(mob_type, distance):
    params, static = scenario(
        "mob_rotation",
        time_limit=10**6,
        mob_type=mob_type,
        enemy_distance=distance,
        spawn_jitter=0.0,
    )
    world = sims.reset(jax.random.key(0), params, static)
    return world, params


def test_rested_hit_deals_full_damage_and_spam_deals_less():
    world, params = _duel(int(const.MobType.ZOMBIE), 2.0)
    look = commands.target_enemy()
    world = STEP(world, look, params)
    assert bool(world.aim.enemy_targeted)
    h0 = float(world.mobs.health[0])
    hit = STEP(world, commands.make(attack=1, look_at_enemy=True), params)
    armour = 1 - const.ARMOR_REDUCTION * const.MOB_ARMOR[const.MobType.ZOMBIE]
    assert abs(h0 - float(hit.mobs.health[0]) - const.ATTACK_DAMAGE * armour) < 1e-4
    assert abs(float(hit.events.damage_dealt) - const.ATTACK_DAMAGE * armour) < 1e-4
    # keep swinging: after the invulnerability the next hit is weak (no rest since the last swing)
    w = hit
    dealt = []
    for _ in range(12):
        w = STEP(w, commands.make(look_at_enemy=True), params)
        dealt.append(float(w.events.damage_dealt))
    late = [d for d in dealt if d > 0]
    assert late and max(late) < 0.5 * const.ATTACK_DAMAGE


def test_creeper_fuse_explodes_after_30_ticks_and_cancels_when_left():
    world, params = _duel(int(const.MobType.CREEPER), 2.0)
    w = world
    fuses = []
    for _ in range(40):
        w = STEP(w, commands.noop(), params)
        fuses.append((int(w.mobs.fuse[0]), bool(w.mobs.alive[0]), float(w.events.damage_taken)))
        if not fuses[-1][1]:
            break
    ticks = len(fuses)
    assert not fuses[-1][1], "the creeper should have exploded"
    assert fuses[-1][2] > 5.0 and bool(w.mission_over)
    assert ticks <= const.CREEPER_FUSE + 2
    # light it, then teleport the agent far away: the fuse burns down instead of exploding
    w = world
    for _ in range(10):
        w = STEP(w, commands.noop(), params)
    lit = int(w.mobs.fuse[0])
    assert lit > 0
    far = w.agent.pos + jnp.asarray([0.0, 0.0, 0.0]).at[0].set(
        -jnp.sign(w.mobs.pos[0, 0] - w.agent.pos[0]) * 8.0
    )
    w = w.replace(agent=w.agent.replace(pos=far))
    w = STEP(w, commands.noop(), params)
    assert int(w.mobs.fuse[0]) < lit and bool(w.mobs.alive[0])


def test_zombie_walks_up_and_hits_for_three():
    world, params = _duel(int(const.MobType.ZOMBIE), 6.0)
    w = world
    taken = []
    for _ in range(120):
        w = STEP(w, commands.noop(), params)
        taken.append(float(w.events.damage_taken))
    hits = [t for t in taken if t > 0]
    assert hits and abs(hits[0] - const.ZOMBIE_DAMAGE) < 1e-5
    assert float(w.agent.health) < 20.0


def test_skeleton_arrows_hurt_in_the_open_but_not_behind_a_wall():
    params, static = scenario("skeleton_arena", time_limit=10**6, spawn_jitter=0.0)
    world = sims.reset(jax.random.key(1), params, static)
    w = world
    for _ in range(300):
        w = STEP(w, commands.noop(), params)
    assert float(w.agent.health) < 20.0
    # a wall between them, two blocks high and wide, in front of the agent
    a = np.floor(np.asarray(world.agent.pos)).astype(int)
    e = np.floor(np.asarray(world.mobs.pos[0])).astype(int)
    grid = np.asarray(world.grid).copy()
    step_dir = np.sign(e - a)
    x = a[0] + 2 * step_dir[0]
    grid[x, 1:6, :] = const.Block.WALL
    walled = sims.with_grid(world, grid)
    for _ in range(300):
        walled = STEP(walled, commands.noop(), params)
    assert float(walled.agent.health) == 20.0

"""The arrow pool's size: `arrows_in_flight` is exact, and a pool that size never loses a shot."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _worlds import scenario

import sims
from sims import arrows as arrows_lib
from sims import commands
from sims import constants as const
from sims.state import Arrows


def _empty_pool(n: int) -> Arrows:
    return Arrows(alive=jnp.zeros(n, bool), pos=jnp.zeros((n, 3)), vel=jnp.zeros((n, 3)),
                  age=jnp.zeros(n, jnp.int32))


@pytest.mark.parametrize("interval", [10, 20, 29, 40, 120])
def test_arrows_in_flight_is_the_most_that_fly_at_once(interval):
    """Shots every interval + 1 ticks of arrows that meet nothing (high above an empty world):
    the most alive at once is arrows_in_flight, and a pool of that size takes every shot."""
    params, _ = scenario("skeleton_arena")
    need = arrows_lib.arrows_in_flight(interval)
    columns = jnp.zeros((4, 4), jnp.uint32)
    far = jnp.full(3, -1e4)  # the agent's box, nowhere near

    @jax.jit
    def tick(pool, shoot):
        pool = arrows_lib.spawn(pool, shoot, jnp.asarray([2.0, 1e4, 2.0]),
                                jnp.asarray([1.0, 0.0, 0.0]), jnp.zeros(3), params)
        flying, spawned = jnp.sum(pool.alive), jnp.sum(pool.alive & (pool.age == 0))
        pool, _, _ = arrows_lib.fly(columns, 4, pool, far, far, params)
        return pool, flying, spawned

    for size in (need, need - 1):
        if size < 1:
            continue
        pool, most, lost = _empty_pool(size), 0, 0
        for t in range(4 * const.ARROW_LIFETIME):
            shoot = t % (interval + 1) == 0
            pool, flying, spawned = tick(pool, shoot)
            lost += int(shoot and int(spawned) == 0)
            most = max(most, int(flying))
        if size == need:
            assert lost == 0 and most == need  # no shot lost, and the pool fills: the bound holds
        else:
            assert lost > 0


def test_a_skeleton_shoots_every_interval_plus_one_ticks():
    params, static = scenario("skeleton_arena", time_limit=10**6, spawn_jitter=0.0)
    w = sims.reset(jax.random.key(1), params, static)
    step = jax.jit(sims.step)
    shots = []
    for t in range(250):
        w = step(w, commands.noop(), params)
        fresh = np.asarray(w.arrows.alive & (w.arrows.age == 1))
        if fresh.any():
            shots.append(t)
    gaps = np.diff(shots)
    assert len(shots) >= 5
    np.testing.assert_array_equal(gaps, int(params.skeleton_shoot_interval) + 1)


def test_the_default_pool_changes_nothing_against_a_large_one():
    """Skeleton fights in the obstacle arena with the default pool and with 8 arrow slots step
    identically under random commands, and the large pool never uses a slot past the default's."""
    from _worlds import random_command

    params, small = scenario("mob_rotation", time_limit=10**6)
    _, large = scenario("mob_rotation", time_limit=10**6, n_arrows=8)
    n = small.n_arrows

    def play(static):
        worlds = jax.vmap(lambda k: sims.reset(k, params, static, mission=0))(
            jax.random.split(jax.random.key(4), 16))

        def tick(worlds, key):
            cmd = jax.vmap(random_command)(jax.random.split(key, 16))
            worlds = jax.vmap(sims.step, in_axes=(0, 0, None))(worlds, cmd, params)
            alive = worlds.arrows.alive
            return worlds, (jnp.sum(alive[:, :n]), jnp.any(alive[:, n:]))

        return jax.lax.scan(tick, worlds, jax.random.split(jax.random.key(5), 250))

    (a, (flying, _)), (b, (_, beyond)) = jax.jit(play, static_argnums=0)(small), \
        jax.jit(play, static_argnums=0)(large)
    assert int(jnp.sum(flying)) > 100  # the skeletons did shoot
    assert not bool(jnp.any(beyond))
    for field in ("health", "pos", "yaw"):
        np.testing.assert_array_equal(getattr(a.agent, field), getattr(b.agent, field))
    np.testing.assert_array_equal(a.mobs.pos, b.mobs.pos)
    np.testing.assert_array_equal(a.arrows.pos, b.arrows.pos[:, :n])


def test_a_pool_too_small_for_the_shooting_rate_is_refused():
    with pytest.raises(sims.ScenarioError, match="n_arrows=2 loses shots"):
        sims.make_scenario("skeleton_arena", skeleton_shoot_interval=20)
    sims.make_scenario("skeleton_arena", skeleton_shoot_interval=20, n_arrows=3)

"""step is pure: jitted == eager, vmapped == per world, same key same run, frozen when over."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _worlds import batched_reset, one, random_command, random_rollout, scenario

import sims


def _leaves(w):
    return [np.asarray(x) for x in jax.tree.leaves(w.replace(key=jax.random.key_data(w.key)))]


def _assert_same(a, b, atol=0.0):
    for x, y in zip(_leaves(a), _leaves(b), strict=True):
        np.testing.assert_allclose(x, y, atol=atol)


STEP = jax.jit(sims.step)
B = 4


def _mob_rotation_step():
    params, static = scenario("mob_rotation", time_limit=10**6)
    worlds = batched_reset(static)(jax.random.split(jax.random.key(0), B), params)
    cmds = jax.vmap(random_command)(jax.random.split(jax.random.key(1), B))
    batched = jax.jit(jax.vmap(sims.step, in_axes=(0, 0, None)))(worlds, cmds, params)
    return params, worlds, cmds, batched


def test_vmapped_equals_per_world():
    params, worlds, cmds, batched = _mob_rotation_step()
    for i in range(B):
        single = STEP(one(worlds, i), one(cmds, i), params)
        _assert_same(single, one(batched, i), atol=1e-5)


@pytest.mark.slow  # op by op, the step's inner loops run in Python: about 90 s
def test_jitted_equals_eager():
    params, worlds, cmds, batched = _mob_rotation_step()
    with jax.disable_jit():
        eager = sims.step(one(worlds, 0), one(cmds, 0), params)
    _assert_same(eager, one(batched, 0), atol=1e-4)


def test_same_key_same_trajectory():
    # test_physics's rollout program (same scenario and shapes: one compile for both files)
    params, static = scenario("obstacle_arena", time_limit=10**6)
    worlds = batched_reset(static)(jax.random.split(jax.random.key(0), 8), params)
    run = random_rollout(static, 120)
    a, _ = run(worlds, jax.random.key(3), params)
    b, _ = run(worlds, jax.random.key(3), params)
    _assert_same(a, b)


def test_finished_world_is_frozen_with_empty_events():
    params, static = scenario("skeleton_arena", time_limit=5)
    w = sims.reset(jax.random.key(0), params, static)
    for _ in range(5):
        w = STEP(w, sims.commands.move_forward(), params)
    assert bool(w.mission_over) and int(w.tick) == 5
    after = STEP(w, sims.commands.make(forward=1, jump=True, turn=20.0), params)
    np.testing.assert_array_equal(np.asarray(after.agent.pos), np.asarray(w.agent.pos))
    assert int(after.tick) == 5 and float(after.agent.yaw) == float(w.agent.yaw)
    assert float(after.events.damage_taken) == 0.0 and not bool(after.events.agent_died)


def test_command_helpers_cover_the_thesis_actions():
    c = sims.commands
    assert int(c.move_forward()["forward"]) == 1 and int(c.move_backward()["forward"]) == -1
    assert int(c.move_left()["strafe"]) == -1 and int(c.move_right()["strafe"]) == 1
    assert int(c.stop_strafe()["strafe"]) == 0 and int(c.stop_move()["forward"]) == 0
    assert int(c.start_attack()["attack"]) == 1 and int(c.stop_attack()["attack"]) == 0
    assert bool(c.target_enemy()["look_at_enemy"]) and bool(c.turn_towards_enemy()["turn_to_enemy"])
    assert [tuple(int(v) for v in c.compass_settings(jnp.int32(i))) for i in range(8)] == [
        (int(c.move(d)["forward"]), int(c.move(d)["strafe"])) for d in c.COMPASS
    ]
    assert set(c.noop()) == set(c.FIELDS)
    try:
        c.make(speed=1)
    except KeyError as e:
        assert "speed" in str(e)
    else:
        raise AssertionError("unknown field accepted")

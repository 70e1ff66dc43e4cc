"""The functional SimEnv: actions map to the thesis's commands, the observation vector matches
the observation dict, Table 2's reward, terminated vs truncated, and full episodes."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sims
from sims import commands
from sims.commands import KEEP
from sims.env import (
    FIGHT_ACTIONS,
    FIGHT_OBSERVATION,
    ActionError,
    DiscreteActions,
    MultiDiscreteActions,
    SimEnv,
    end_flags,
    fight_reward,
    jit_reset,
    jit_step,
)

FIGHT_MULTI_ACTIONS = MultiDiscreteActions.of(
    [
        [("forward", {"forward": 1}), ("stop", {"forward": 0}), ("backward", {"forward": -1})],
        [("left", {"strafe": -1}), ("stop", {"strafe": 0}), ("right", {"strafe": 1})],
        [
            ("start attack", {"attack": 1}),
            ("no-op", {}),
            ("stop attack", {"attack": 0}),
            ("target enemy", {"look_at_enemy": True}),
        ],
    ]
)
"""A MultiDiscrete([3, 3, 4]) action set (the thesis's 'multi' groups; Table 3 itself is
`train.thesis.spaces`)."""

TARGET = FIGHT_ACTIONS.names.index("target enemy")
ATTACK = FIGHT_ACTIONS.names.index("start attack")


@pytest.fixture(scope="module")
def env() -> SimEnv:
    return SimEnv("skeleton_arena")


@pytest.fixture(scope="module")
def start(env):
    return jit_reset(env, jax.random.key(0), env.default_params)


def test_fight_actions_write_the_thesis_commands():
    expected = {  # action -> fields it writes (all others stay at their no-op value)
        "move forward": {"forward": 1}, "move backward": {"forward": -1},
        "stop move": {"forward": 0}, "move left": {"strafe": -1}, "move right": {"strafe": 1},
        "stop strafe": {"strafe": 0}, "target enemy": {"look_at_enemy": True},
        "start attack": {"attack": 1}, "stop attack": {"attack": 0},
    }
    assert FIGHT_ACTIONS.names == tuple(expected)
    assert FIGHT_ACTIONS.space().n == 9
    noop = commands.noop()
    for i, (name, fields) in enumerate(expected.items()):
        cmd = FIGHT_ACTIONS.command(jnp.int32(i))
        assert set(cmd) == set(commands.FIELDS)
        for k in commands.FIELDS:
            assert cmd[k] == fields.get(k, noop[k]), (name, k)
            assert cmd[k].dtype == noop[k].dtype


def test_multi_discrete_composes_dimensions():
    space = FIGHT_MULTI_ACTIONS.space()
    assert list(space.nvec) == [3, 3, 4]
    cmd = FIGHT_MULTI_ACTIONS.command(jnp.asarray([0, 2, 3]))  # forward, right, target enemy
    assert (cmd["forward"], cmd["strafe"], cmd["attack"]) == (1, 1, KEEP)
    assert bool(cmd["look_at_enemy"])
    cmd = FIGHT_MULTI_ACTIONS.command(jnp.asarray([2, 1, 1]))  # backward, stop strafe, no-op
    assert (cmd["forward"], cmd["strafe"], cmd["attack"]) == (-1, 0, KEEP)
    assert not bool(cmd["look_at_enemy"])


def test_bad_action_sets_are_refused():
    with pytest.raises(ActionError, match="at least one"):
        DiscreteActions.of([])
    with pytest.raises(ActionError, match="'fly'"):
        DiscreteActions.of([("fly", {"fly": jnp.asarray(1)})])
    with pytest.raises(ActionError, match="unknown command field"):
        MultiDiscreteActions.of([[("up", {"levitate": 1})]])
    with pytest.raises(TypeError, match="scenario"):
        SimEnv(42)


def test_reward_is_table_2():
    def obs(dealt=0.0, taken=0.0, killed=False, died=False):
        return {"damage_dealt": jnp.float32(dealt), "damage_taken": jnp.float32(taken),
                "enemy_killed": jnp.asarray(killed), "agent_died": jnp.asarray(died)}

    assert float(fight_reward(obs())) == pytest.approx(-0.1)
    assert float(fight_reward(obs(dealt=2.0))) == pytest.approx(-0.1 + 20)
    assert float(fight_reward(obs(dealt=1.5, killed=True))) == pytest.approx(-0.1 + 15 + 1000)
    assert float(fight_reward(obs(taken=3.0))) == pytest.approx(-0.1 - 30)
    assert float(fight_reward(obs(taken=4.0, died=True))) == pytest.approx(-0.1 - 40 - 1000)


def test_observation_vector_matches_the_dict(env, start):
    obs_vec, world = start
    d = sims.observe(world, env.default_params)
    assert obs_vec.shape == (len(FIGHT_OBSERVATION.features),) and obs_vec.dtype == jnp.float32
    assert env.observation_space().contains(np.asarray(obs_vec))
    by_name = dict(zip(FIGHT_OBSERVATION.names, np.asarray(obs_vec), strict=True))
    distance = float(d["enemy_distance"])
    assert by_name["enemy distance / 10"] == pytest.approx(distance / 10, rel=1e-6)
    assert by_name["enemy yaw / 180"] == pytest.approx(float(d["enemy_yaw"]) / 180, abs=1e-6)
    assert by_name["health / 20"] == pytest.approx(float(d["health"]) / 20)
    assert by_name["enemy targeted?"] == float(d["enemy_targeted"])
    assert by_name["enemy in range?"] == float(d["enemy_distance"] < 3.5)
    assert by_name["safe distance?"] == float(d["enemy_distance"] > 2.5)
    assert by_name["forward state"] == float(d["forward_state"])


def test_step_applies_the_action_and_stays_in_space(env, start):
    obs, world = start
    params = env.default_params
    space = env.observation_space()
    names = FIGHT_OBSERVATION.names
    fwd, strafe = names.index("forward state"), names.index("strafe state")
    attack = names.index("attack state")
    # action -> (forward, strafe, attack) settings the world keeps afterwards (Malmö persistence)
    script = [(0, (1, 0, 0)), (3, (1, -1, 0)), (2, (0, -1, 0)), (7, (0, -1, 1)), (5, (0, 0, 1)),
              (4, (0, 1, 1)), (1, (-1, 1, 1)), (8, (-1, 1, 0))]
    for i, (action, settings) in enumerate(script):
        obs, world, reward, term, trunc, info = jit_step(env, jax.random.key(i), world,
                                                         jnp.int32(action), params)
        assert space.contains(np.asarray(obs))
        assert (world.agent.forward, world.agent.strafe, world.agent.attacking) == settings
        assert (obs[fwd], obs[strafe], obs[attack]) == settings
        assert float(reward) == pytest.approx(-0.1 + 10 * float(info["damage_dealt"])
                                              - 10 * float(info["damage_taken"]))
    assert int(world.tick) == len(script)


def test_same_key_same_world_and_mob_rotation_varies_the_enemy():
    env = SimEnv("mob_rotation")
    obs_a, world_a = jit_reset(env, jax.random.key(5), env.default_params)
    obs_b, world_b = jit_reset(env, jax.random.key(5), env.default_params)
    np.testing.assert_array_equal(world_a.grid, world_b.grid)
    np.testing.assert_array_equal(obs_a, obs_b)
    kinds = {int(jit_reset(env, jax.random.key(k), env.default_params)[1].mobs.kind[0])
             for k in range(12)}
    assert kinds == {0, 1, 2}


def test_end_flags_tell_time_limit_from_events(env, start):
    _, world = start
    params = env.default_params
    limit = int(params.time_limit)
    running = world.replace(tick=jnp.int32(5))
    assert tuple(map(bool, end_flags(running, params))) == (False, False)
    timed_out = world.replace(tick=jnp.int32(limit), mission_over=jnp.asarray(True))
    assert tuple(map(bool, end_flags(timed_out, params))) == (False, True)
    died = timed_out.replace(events=world.events.replace(agent_died=jnp.asarray(True)),
                             agent=world.agent.replace(health=jnp.float32(0.0)))
    assert tuple(map(bool, end_flags(died, params))) == (True, False)
    killed = world.replace(tick=jnp.int32(40), mission_over=jnp.asarray(True),
                           events=world.events.replace(enemy_killed=jnp.asarray(True)),
                           mobs=world.mobs.replace(alive=jnp.zeros_like(world.mobs.alive)))
    assert tuple(map(bool, end_flags(killed, params))) == (True, False)


def test_time_limit_truncates(env, start):
    _, world = start
    params = env.default_params.replace(time_limit=jnp.int32(4))
    flags = []
    for i in range(4):
        _, world, _, term, trunc, _ = jit_step(env, jax.random.key(i), world, jnp.int32(2), params)
        flags.append((bool(term), bool(trunc)))
    assert flags == [(False, False)] * 3 + [(False, True)]


def test_aiming_and_attacking_kills_the_skeleton(env, start):
    """A scripted fighter (aim every other tick, close in, one swing per 12 ticks so each hit
    lands at full strength past the invulnerability) ends the episode by an event, and the
    returns add up to Table 2 over the recorded damage."""
    _, world = start
    params = env.default_params.replace(time_limit=jnp.int32(1000))
    forward, stop, stop_attack = (FIGHT_ACTIONS.names.index(n)
                                  for n in ("move forward", "stop move", "stop attack"))
    total, dealt, taken, steps = 0.0, 0.0, 0.0, 0
    term = trunc = False
    obs = start[0]
    while not (term or trunc) and steps < 1000:
        distance = 10 * float(obs[0])  # "enemy distance / 10"
        phase = steps % 12
        if phase in (3, 4):
            action = ATTACK if phase == 3 else stop_attack
        elif phase % 2 == 0:
            action = TARGET
        else:
            action = forward if distance > 2.8 else stop
        obs, world, reward, term, trunc, info = jit_step(env, jax.random.key(steps), world,
                                                         jnp.int32(action), params)
        term, trunc = bool(term), bool(trunc)
        total += float(reward)
        dealt += float(info["damage_dealt"])
        taken += float(info["damage_taken"])
        steps += 1
    assert term and not trunc
    killed = bool(world.events.enemy_killed)
    died = bool(world.events.agent_died)
    assert killed or died
    assert dealt > 0
    expected = -0.1 * steps + 10 * dealt - 10 * taken + 1000 * killed - 1000 * died
    assert total == pytest.approx(expected, rel=1e-4, abs=1e-2)

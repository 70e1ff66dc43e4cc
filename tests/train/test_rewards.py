"""Reward functions of learning nodes: Table 2 against hand-worked numbers and the simulator
env's own reward, Table 9 per status, the terminal-on-success rule."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbt.status import FAILURE, INVALID, RUNNING, SUCCESS
from train.nodes.rewards import NodeTrace, StatusReward, ends_on_success, step_penalty
from train.thesis.rewards import FightReward, fight_reward, status_reward


def _obs(dealt=0.0, taken=0.0, killed=False, died=False):
    return {"damage_dealt": jnp.float32(dealt), "damage_taken": jnp.float32(taken),
            "enemy_killed": jnp.bool_(killed), "agent_died": jnp.bool_(died)}


def _node(status):
    return NodeTrace(jnp.bool_(status != INVALID), jnp.int8(status), jnp.int32(0), None)


@pytest.mark.parametrize("next_obs,expected", [
    (_obs(), -0.1),
    (_obs(dealt=2.5), -0.1 + 25.0),
    (_obs(taken=3.0), -0.1 - 30.0),
    (_obs(dealt=4.0, killed=True), -0.1 + 40.0 + 1000.0),
    (_obs(taken=2.0, died=True), -0.1 - 20.0 - 1000.0),
])
def test_fight_reward_table2(next_obs, expected):
    r = fight_reward(_obs(), next_obs, _node(RUNNING))
    assert r.dtype == jnp.float32
    np.testing.assert_allclose(float(r), expected, rtol=1e-6)


def test_fight_reward_reads_only_the_next_observation():
    before = _obs(dealt=9.0, taken=9.0, killed=True, died=True)
    np.testing.assert_allclose(float(fight_reward(before, _obs(), _node(SUCCESS))), -0.1,
                               rtol=1e-6)


def test_fight_reward_matches_the_sim_env_reward():
    """The simulator's gym-style env computes the same Table 2 (the two share its weights)."""
    from sims.env import fight_reward as env_reward

    key = jax.random.key(0)
    k1, k2, k3, k4 = jax.random.split(key, 4)
    n = 64
    obs = {"damage_dealt": jax.random.uniform(k1, (n,)) * 5,
           "damage_taken": jax.random.uniform(k2, (n,)) * 5,
           "enemy_killed": jax.random.bernoulli(k3, 0.2, (n,)),
           "agent_died": jax.random.bernoulli(k4, 0.2, (n,))}
    ours = jax.vmap(lambda o: fight_reward(o, o, _node(RUNNING)))(obs)
    np.testing.assert_allclose(ours, jax.vmap(env_reward)(obs), rtol=1e-5, atol=1e-4)


def test_fight_reward_has_the_sim_env_weights():
    """Table 2's weights exist once: `sims.env.FIGHT_REWARD`, which the node reward extends."""
    from dataclasses import asdict

    from sims.env import FIGHT_REWARD, FightRewardWeights

    assert isinstance(fight_reward, FightRewardWeights)
    assert asdict(fight_reward) == asdict(FIGHT_REWARD)
    assert asdict(FIGHT_REWARD) == {"step": -0.1, "dealt": 10.0, "kill": 1000.0,
                                    "taken": -10.0, "death": -1000.0}


def test_fight_reward_weights_are_settings():
    r = FightReward(step=0.0, dealt=1.0, kill=0.0, taken=0.0, death=0.0)
    assert float(r(_obs(), _obs(dealt=3.0, killed=True), _node(RUNNING))) == 3.0


@pytest.mark.parametrize("status,expected", [
    (SUCCESS, 100.0), (RUNNING, -0.5), (FAILURE, -10.0), (INVALID, 0.0)])
def test_status_reward_table9(status, expected):
    assert float(status_reward(_obs(), _obs(), _node(status))) == expected
    assert bool(ends_on_success(_obs(), _obs(), _node(status))) == (status == SUCCESS)


def test_status_reward_vmaps_over_worlds():
    statuses = jnp.asarray([SUCCESS, RUNNING, FAILURE, SUCCESS], jnp.int8)
    nodes = NodeTrace(statuses != INVALID, statuses, jnp.zeros(4, jnp.int32), None)
    r = jax.vmap(StatusReward(success=1.0, running=0.0, failure=-1.0),
                 in_axes=(None, None, NodeTrace(0, 0, 0, None)))(_obs(), _obs(), nodes)
    np.testing.assert_array_equal(r, [1.0, 0.0, -1.0, 1.0])


def test_step_penalty():
    assert float(step_penalty(-0.5)(_obs(), _obs(), _node(RUNNING))) == -0.5

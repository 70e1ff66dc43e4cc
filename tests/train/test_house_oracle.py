"""The hand-written policies over the learned nodes' action sets (`train.thesis.house_oracle`):
they issue only their action set's commands and choose as documented (their aim onto a real
face is tested in test_exp4, beside the simulator steps it shares)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from sims import commands
from sims.constants import Block
from train.thesis import exp4
from train.thesis import house_oracle as oracle
from train.thesis.house_leaves import GOAL
from train.thesis.spaces import house_actions


class _Board(dict):
    def __init__(self, values):
        super().__init__(values)
        self.known = {k: jnp.asarray(True) for k in values}


@pytest.fixture(scope="module")
def env():
    return exp4.worlds("walls")


def _obs(env, **fields):
    obs = dict(env.example_obs())
    obs.update(agent_position=jnp.asarray([12.5, 4.0, 5.5]), agent_yaw=jnp.asarray(0.0),
               agent_pitch=jnp.asarray(0.0))
    for k, v in fields.items():
        obs[k] = jnp.asarray(v, obs[k].dtype).reshape(obs[k].shape)
    return obs


def _around(**cells):
    """Air over a dirt floor; the agent at (12.5, 4, 5.5) looks +z: the cell ahead is (1, ., 2)."""
    s = np.zeros((3, 4, 3), np.int32)
    s[:, 0, :] = Block.DIRT
    for where, block in cells.items():
        s[int(where[1]), int(where[2]), int(where[3])] = block
    return s


@pytest.mark.parametrize("targeting", [False, True])
def test_choose_from_issues_exactly_the_chosen_actions_command(env, targeting):
    actions = house_actions(targeting)
    obs, bb, noop = _obs(env), _Board({}), commands.noop()
    for i, action in enumerate(actions):
        node = oracle.choose_from("probe", actions, lambda o, b, i=i: jnp.asarray(i))
        got = node.fn(obs, bb).command
        want = action.fn(obs, bb).command
        for field, value in got.items():
            expected = want.get(field, noop[field])
            assert np.asarray(value) == np.asarray(expected).astype(np.asarray(value).dtype), \
                (action.name, field)
        assert set(want) <= set(got)


def test_targeting_turns_along_the_larger_angle_and_rests_when_aimed(env):
    names = [a.name for a in house_actions(True)]

    def pick(yaw, pitch):
        obs = _obs(env, face_yaw=yaw, face_pitch=pitch)
        return names[int(oracle.targeting_choice(obs, _Board({})))]

    assert pick(20.0, 5.0) == "turn right"
    assert pick(-20.0, 5.0) == "turn left"
    assert pick(3.0, -30.0) == "pitch up"
    assert pick(3.0, 30.0) == "pitch down"
    assert pick(0.0, 0.0) == "no-op"


def test_movement_turns_walks_jumps_and_side_steps(env):
    names = [a.name for a in house_actions(False)]

    def pick(goal, **fields):
        obs = _obs(env, **fields)
        return names[int(oracle.movement_choice(obs, _Board({GOAL: jnp.asarray(goal)})))]

    ahead = [12.5, 4.0, 12.0, 0.0]
    assert pick([12.5, 4.0, -3.0, 0.0]) in ("turn left", "turn right")  # behind
    assert pick(ahead, surroundings=_around()) == "move N"
    assert pick([9.0, 4.0, 12.0, 0.0], surroundings=_around()) in ("move NE", "move NW")  # 28 deg
    feet = np.zeros(8, bool)
    feet[0] = True
    assert pick(ahead, blocked=feet, surroundings=_around(c112=Block.DIRT)) == "jump"
    # a block at head height ahead: no jump clears it, so it side-steps
    walled = pick([13.0, 4.0, 12.0, 0.0], blocked=feet,
                  surroundings=_around(c112=Block.PLANKS, c122=Block.PLANKS))
    assert walled in ("move E", "move W")


def test_measure_bound_pairs_the_missions_both_finish(tmp_path, monkeypatch):
    """The paired ratio uses only missions both trees finish (hand-made evaluations)."""
    made = {"Oracle": exp4.HouseEval(np.array([1, 1, 0, 1], bool), np.array([100, 200, 900, 50]),
                                     np.array([31, 31, 3, 31]), np.zeros(4, bool)),
            "Manual": exp4.HouseEval(np.array([1, 0, 1, 1], bool), np.array([50, 900, 80, 50]),
                                     np.array([31, 9, 31, 31]), np.zeros(4, bool))}
    order = iter(["Oracle", "Manual"])
    monkeypatch.setattr(exp4, "compile_house", lambda tree, env: tree)
    monkeypatch.setattr(exp4, "evaluate", lambda *a, **k: made[next(order)])
    result = oracle.measure_bound(tmp_path, missions=4, max_steps=900)
    assert result["paired"]["missions"] == 2  # missions 0 and 3
    assert result["paired"]["mean_steps"] == {"Oracle": 75.0, "Manual": 50.0}
    assert result["paired"]["oracle_over_manual"] == pytest.approx(1.5)
    assert [r["configuration"] for r in result["rows"]] == ["Oracle", "Manual"]
    assert (tmp_path / "table.json").exists()

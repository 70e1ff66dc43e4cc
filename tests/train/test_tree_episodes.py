"""Node-episode boundaries on a hand-made world whose schedule switches the node on and off:
ticked, not ticked, ticked again, mission end (terminated or truncated), terminal on SUCCESS."""

from __future__ import annotations

import gymnasium.spaces as spaces
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbt import (
    RUNNING,
    SUCCESS,
    Action,
    Condition,
    Entry,
    Feature,
    LearningAction,
    Remember,
    Sequence,
    act,
)
from train.algos.dqn import DQNConfig
from train.envs.worlds import FunctionalWorlds
from train.nodes.learners import NodeLearner
from train.nodes.rewards import ends_on_success
from train.nodes.trainer import TreeConfig, TreeLearningSetup, make_tree_trainer
from train.thesis.rewards import status_reward

SCHEDULE = (True, True, False, True, True, True)  # the node is ticked at these mission ticks
LENGTH = len(SCHEDULE)  # the mission ends after its 6th tick


def schedule_world(ends_by: str) -> FunctionalWorlds:
    """obs: the mission tick `t` and `on` = SCHEDULE[t]; the mission ends after LENGTH ticks,
    terminated (an event) or truncated (the time limit)."""
    table = jnp.asarray(SCHEDULE)

    def obs_of(t):
        return {"t": t, "on": table[jnp.minimum(t, LENGTH - 1)]}

    def reset(key):
        del key
        t = jnp.zeros((), jnp.int32)
        return obs_of(t), t

    def step(key, t, command):
        del key, command
        t = t + 1
        end = t >= LENGTH
        return obs_of(t), t, end & (ends_by == "terminated"), end & (ends_by == "truncated")

    return FunctionalWorlds(reset, step, {"a": jnp.zeros((), jnp.int32)}, time_limit=LENGTH)


def schedule_tree(status_actions: bool = False):
    """`->[ remember count += 1, (on?), *N ]`; N sees the mission tick and the blackboard count
    (so the tree state must be reset with the world)."""
    count = Remember("count", lambda obs, bb: bb["count"] + 1)
    on = Condition("on?", lambda obs, bb: obs["on"])
    s1 = RUNNING if status_actions else SUCCESS
    actions = (Action("a0", lambda obs, bb: act(SUCCESS, a=0)),
               Action("a1", lambda obs, bb: act(s1, a=1)))
    features = (
        Feature("t", lambda obs, bb: obs["t"].astype(jnp.float32).reshape(1),
                spaces.Box(-np.inf, np.inf, shape=(1,))),
        Feature("count", lambda obs, bb: bb["count"].reshape(1),
                spaces.Box(-np.inf, np.inf, shape=(1,))),
    )
    return Sequence([count, on, LearningAction("N", actions, observation=features)])


def tick_reward(obs, next_obs, node):
    """The mission tick the reward belongs to, so each transition shows where it came from."""
    del next_obs, node
    return obs["t"].astype(jnp.float32)


def run(learner: NodeLearner, ends_by: str, status_actions: bool = False, chunks: int = 2,
        steps: int = 8):
    setup = TreeLearningSetup(
        schedule_tree(status_actions), schedule_world(ends_by), {"N": learner},
        TreeConfig(num_worlds=1, rollout_steps=steps, total_steps=steps, updates_per_call=1,
                   pool_size=1),
        blackboard=[Entry("count")])
    trainer = make_tree_trainer(setup)
    params = trainer.act_params(trainer.init_params(jax.random.key(0)), {"N": 1.0})
    key = jax.random.key(1)
    pool = setup.env.make_pool(key, 1)
    carry = trainer.rollout.init(key, params)
    run_chunk = jax.jit(trainer.rollout.run)
    out = []
    for k in jax.random.split(key, chunks):
        carry, (emitted, stats) = run_chunk(params, carry, pool, k)
        out.append((emitted["N"], stats))
    node = jax.tree.map(lambda *a: np.concatenate(a)[:, 0], *[o[0] for o in out])
    stats = jax.tree.map(lambda *a: np.concatenate(a)[:, 0], *[o[1] for o in out])
    return node, stats


def _transitions(node):
    """(mission tick of the transition, its fields) for every valid emitted transition."""
    tr = node.transition
    rows = []
    for s in np.flatnonzero(node.valid):
        rows.append(dict(t=int(tr.obs[s, 0]), count=float(tr.obs[s, 1]),
                         next_t=float(tr.next_obs[s, 0]), next_count=float(tr.next_obs[s, 1]),
                         reward=float(tr.reward[s]), term=bool(tr.terminated[s]),
                         trunc=bool(tr.truncated[s]), action=int(tr.action[s]),
                         done=bool(node.episode_done[s]), ret=float(node.episode_return[s]),
                         length=int(node.episode_length[s])))
    return rows


LEARNER = DQNConfig(widths=(4,), learning_starts=0)


@pytest.mark.parametrize("not_ticked", ["terminal", "truncate"])
@pytest.mark.parametrize("ends_by,bootstraps", [("terminated", True), ("truncated", True),
                                                ("truncated", False)])
def test_episode_boundaries(not_ticked, ends_by, bootstraps):
    learner = NodeLearner(LEARNER, tick_reward, not_ticked=not_ticked,
                          time_limit_bootstraps=bootstraps)
    node, stats = run(learner, ends_by)
    rows = _transitions(node)
    # 16 ticks: missions of ticks 0-5, 6-11, then 12-14 emitted (tick 15 still pending)
    ticks = [r["t"] for r in rows]
    assert ticks == [0, 1, 3, 4, 5, 0, 1, 3, 4, 5, 0, 1]
    for r in rows:
        assert r["reward"] == r["t"]
        assert r["count"] == r["t"] + 1  # the blackboard restarted with each mission
    by_t = {r["t"]: r for r in rows[:5]}
    # tick 0 -> ticked again at 1: the episode goes on, next obs is what it saw at tick 1
    assert not by_t[0]["term"] and not by_t[0]["trunc"] and by_t[0]["next_t"] == 1
    assert by_t[3]["next_t"] == 4 and not (by_t[3]["term"] or by_t[3]["trunc"])
    # tick 1 -> not ticked at 2: the node's episode ends, per its setting
    assert by_t[1]["term"] == (not_ticked == "terminal")
    assert by_t[1]["trunc"] == (not_ticked == "truncate")
    assert by_t[1]["next_t"] == 2 and by_t[1]["next_count"] == 3
    # tick 5: the mission ends; truncation bootstraps from the final state unless told not to
    mission_terminal = ends_by == "terminated" or not bootstraps
    assert by_t[5]["term"] == mission_terminal and by_t[5]["trunc"] == (not mission_terminal)
    assert by_t[5]["next_t"] == LENGTH  # the node's view of the final observation
    assert by_t[5]["next_count"] == LENGTH  # with the blackboard as the last tick left it
    # finished node-episodes and their returns: {0, 1} and {3, 4, 5}
    done = [(r["t"], r["ret"], r["length"]) for r in rows if r["done"]]
    assert done[:2] == [(1, 0.0 + 1.0, 2), (5, 3.0 + 4.0 + 5.0, 3)]
    # missions: 6 ticks each, ended at emitted-step 5 and 11
    assert np.flatnonzero(stats.mission_done).tolist() == [5, 11]
    assert stats.mission_length[5] == LENGTH


def test_status_reward_and_terminal_on_success():
    """Table 9: reward from the returned status, the node's episode ends on SUCCESS."""
    learner = NodeLearner(LEARNER, status_reward, terminal=ends_on_success)
    node, _ = run(learner, "truncated", status_actions=True, chunks=3)
    rows = _transitions(node)
    assert {r["action"] for r in rows} == {0, 1}  # the random policy tried both
    for r in rows:
        success = r["action"] == 0  # a0 returns SUCCESS, a1 RUNNING
        assert r["reward"] == (100.0 if success else -0.5)
        if success:
            assert r["term"] and r["done"]
        elif r["t"] not in (1, 5):  # not at a schedule gap or a mission end
            assert not r["term"] and not r["trunc"]

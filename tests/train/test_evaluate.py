"""Evaluation of any tree: per-episode reward, health and steps equal a plain Python loop over
the reference interpreter and the unbatched world; the summary is the thesis's max/min/mean."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbt import SUCCESS, Action, Fallback, Sequence, act, compile
from jaxbt.reference import reference
from train.envs.worlds import FunctionalWorlds
from train.nodes import probes as tp
from train.nodes.evaluate import EvalResult, evaluate_tree
from train.nodes.rewards import NodeTrace


def manual_tree():
    """?[ ->[ (target right?), move right ], move left ]: always right."""
    left, right = tp.side_actions()
    return Fallback([Sequence([tp.target_right(), right]), left])


def always_right():
    return Action("move right", lambda obs, bb: act(SUCCESS, move=1))


def health_world():
    """The side world with a `health` that drops by 1 per miss (to check health left)."""
    base = tp.side_world(6, end_on_miss=False)

    def reset(key):
        obs, state = base.reset(key)
        return {**obs, "health": jnp.float32(3.0)}, (state, jnp.float32(3.0))

    def step(key, state, command):
        inner, health = state
        obs, inner, _, _, truncated, _ = base.step(key, inner, command)
        health = health - (obs["hit"] < 0)
        terminated = health <= 0
        return ({**obs, "health": health}, (inner, health), terminated,
                truncated & ~terminated)

    return FunctionalWorlds(reset, step, base.command, base.time_limit)


def python_loop(tree, env, reward_fn, n, key, limit):
    """Each episode on its own: reference ticks, unbatched steps, until the mission ends."""
    ref = reference(tree)
    k_reset, _ = jax.random.split(key)
    rewards, healths, steps = [], [], []
    for k in jax.random.split(k_reset, n):
        obs, state = env.reset(k)
        tree_state, total, t = tree.init(), 0.0, 0
        while True:
            out = ref.tick(None, tree_state, obs)
            nxt, state, _, term, trunc, _ = env.step(None, state, out.command)
            root = NodeTrace(jnp.bool_(True), jnp.int8(out.status), jnp.int32(0), out.trace)
            total += float(reward_fn(obs, nxt, root))
            t += 1
            obs, tree_state = nxt, out.state
            if bool(term) or bool(trunc) or t >= limit:
                break
        rewards.append(total)
        healths.append(float(obs.get("health", np.nan)))
        steps.append(t)
    return np.asarray(rewards), np.asarray(healths), np.asarray(steps)


@pytest.mark.parametrize("tree_fn,world_fn", [(manual_tree, lambda: tp.side_world(8)),
                                              (always_right, health_world)])
def test_evaluate_matches_python_loop(tree_fn, world_fn):
    env = world_fn()
    tree = compile(tree_fn(), env.example_obs(), env.command)
    key = jax.random.key(7)
    ev = evaluate_tree(tree, None, env, tp.hit_reward, 12, key)
    want = python_loop(tree, env, tp.hit_reward, 12, key, env.time_limit)
    np.testing.assert_allclose(ev.reward, want[0], rtol=1e-6)
    np.testing.assert_array_equal(ev.health, want[1])
    np.testing.assert_array_equal(ev.steps, want[2])


def test_manual_tree_is_perfect_and_random_is_not():
    env = tp.side_world(8)
    key = jax.random.key(0)
    perfect = evaluate_tree(compile(manual_tree(), env.example_obs(), env.command), None, env,
                            tp.hit_reward, 50, key)
    assert perfect.summary()["reward"] == {"max": 8.0, "min": 8.0, "mean": 8.0}
    assert np.isnan(perfect.health).all() and (perfect.steps == 8).all()
    random_tree = compile(Sequence([tp.side_node("R")]), env.example_obs(), env.command)
    rnd = evaluate_tree(random_tree, None, env, tp.hit_reward, 200, key)
    assert abs(rnd.summary()["reward"]["mean"]) < 1.0  # uniform left/right: 0 on average


def test_missions_end_at_their_own_time_and_cap():
    env = health_world()
    tree = compile(always_right(), env.example_obs(), env.command)
    ev = evaluate_tree(tree, None, env, tp.hit_reward, 64, jax.random.key(2))
    assert ev.terminated.any() and (~ev.terminated).any()
    assert (ev.health[ev.terminated] <= 0).all()
    assert (ev.steps[~ev.terminated] == 6).all()
    capped = evaluate_tree(tree, None, env, tp.hit_reward, 64, jax.random.key(2), max_steps=2)
    assert capped.steps.max() <= 2


def test_summary_is_max_min_mean():
    r = EvalResult(np.asarray([1.0, 3.0, 8.0]), np.asarray([0.0, 5.0, 10.0]),
                   np.asarray([4, 4, 10]), np.zeros(3, bool))
    assert r.summary() == {"reward": {"max": 8.0, "min": 1.0, "mean": 4.0},
                           "health": {"max": 10.0, "min": 0.0, "mean": 5.0},
                           "steps": {"max": 10.0, "min": 4.0, "mean": 6.0}}


def test_bad_counts_are_refused():
    env = tp.side_world(8)
    tree = compile(manual_tree(), env.example_obs(), env.command)
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate_tree(tree, None, env, tp.hit_reward, 0, jax.random.key(0))

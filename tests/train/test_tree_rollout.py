"""The jitted rollout's per-node transitions equal a step-by-step Python loop over the reference
interpreter and the unbatched world step, with the episode rules applied after the fact."""

from __future__ import annotations

import gymnasium.spaces as spaces
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbt import Condition, Fallback, Feature, LearningAction, Sequence
from jaxbt.reference import reference
from train.algos.dqn import DQNConfig
from train.algos.ppo import PPOConfig
from train.envs.worlds import FunctionalWorlds, SimWorlds
from train.nodes import probes as tp
from train.nodes.learners import NodeLearner
from train.nodes.rewards import NodeTrace
from train.nodes.rollout import can_act, node_view
from train.nodes.trainer import TreeConfig, TreeLearningSetup, make_tree_trainer
from train.thesis.leaves import fight_actions, fight_conditions
from train.thesis.rewards import fight_reward

SMALL_DQN = DQNConfig(widths=(8,), learning_starts=0, batch_size=8)
SMALL_PPO = PPOConfig(widths=(8,), num_minibatches=1, update_epochs=1)


def _toy_world() -> FunctionalWorlds:
    """The side world, 3 ticks a mission, where a miss at the second tick ends it (terminated),
    so that missions end both ways within a short rollout."""
    base = tp.side_world(3)

    def step(key, state, command):
        obs, state, _, _, truncated, _ = base.step(key, state, command)
        terminated = (obs["t"] == 2) & (obs["hit"] < 0)
        return obs, state, terminated, truncated & ~terminated

    return FunctionalWorlds(base.reset, step, base.command, base.time_limit)


def _toy_setup(not_ticked: str, bootstraps: bool) -> TreeLearningSetup:
    """Two nodes on the side world: A (DQN, left masked on odd ticks) acts in zone, B (PPO,
    also reads the tick as a Box feature) elsewhere; missions as `_toy_world`."""
    odd = Condition("even tick?", lambda obs, bb: obs["t"] % 2 == 0)
    a = LearningAction("A", tp.side_actions(), observation=(tp.target_right(),),
                       masks=(odd, None))
    tick = Feature("tick", lambda obs, bb: obs["t"].astype(jnp.float32).reshape(1),
                   spaces.Box(0.0, 5.0, shape=(1,)))
    b = LearningAction("B", tp.side_actions(), observation=(tp.target_right(), tick))
    zone = Condition("zone?", lambda obs, bb: obs["zone"])
    tree = Fallback([Sequence([zone, a]), b])

    def reward(obs, next_obs, node):
        return next_obs["hit"] + 0.01 * obs["t"].astype(jnp.float32)

    learners = {
        "A": NodeLearner(SMALL_DQN, reward, not_ticked=not_ticked,
                         time_limit_bootstraps=bootstraps),
        "B": NodeLearner(SMALL_PPO, tp.hit_reward, not_ticked=not_ticked,
                         time_limit_bootstraps=bootstraps),
    }
    return TreeLearningSetup(tree, _toy_world(), learners,
                             TreeConfig(num_worlds=3, rollout_steps=6, total_steps=18,
                                        updates_per_call=1, pool_size=4))


def _sim_setup() -> TreeLearningSetup:
    """Figure 15's shape on the simulator with a short time limit: `Fight` (DQN) acts while
    the enemy is close and out of range, `Strike` (PPO) while in range."""
    c = fight_conditions()
    acts = fight_actions()
    names = ("move forward", "move backward", "move left", "move right", "target enemy",
             "start attack", "stop attack")
    fight = LearningAction("Fight", tuple(acts[k] for k in names),
                           observation=(c["enemy in range?"], c["enemy targeted?"]))
    strike = LearningAction("Strike", (acts["target enemy"], acts["start attack"]),
                            observation=(c["enemy targeted?"],))
    tree = Sequence([c["enemy close?"],
                     Fallback([Sequence([c["enemy in range?"], strike]), fight])])
    learners = {"Fight": NodeLearner(SMALL_DQN, fight_reward),
                "Strike": NodeLearner(SMALL_PPO, fight_reward)}
    env = SimWorlds("skeleton_arena", {"time_limit": 25})
    return TreeLearningSetup(tree, env, learners,
                             TreeConfig(num_worlds=2, rollout_steps=20, total_steps=40,
                                        updates_per_call=1, pool_size=1))


def _index(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def _reference_ticks(trainer, act_params, key, chunks):
    """Tick every world with the reference interpreter and step it unbatched, reproducing the
    rollout's key schedule; returns per world, per tick, per node what the node did."""
    ro = trainer.rollout
    env, n, steps = ro.env, ro.num_worlds, ro.steps
    k_init, k_pool, k_run = jax.random.split(key, 3)
    pool = env.make_pool(k_pool, trainer.config.pool_size)
    carry = ro.init(k_init, act_params)
    ref = reference(trainer.tree)
    step_one = jax.jit(env.step)
    reset_done = jax.jit(env.reset_done)
    paths = {info.name: info.path for info in trainer.tree.learning_nodes}
    index = {info.name: info.index for info in trainer.tree.learning_nodes}
    views = {name: jax.jit(lambda o, s, node=b.node, p=paths[name]: node_view(node, p, o, s))
             for name, b in trainer.learners.items()}
    obs = [_index(carry.obs, w) for w in range(n)]
    worlds = [_index(carry.world, w) for w in range(n)]
    states = [trainer.tree.init() for _ in range(n)]
    records = [[] for _ in range(n)]
    chunk_keys = jax.random.split(k_run, chunks)
    for kc in chunk_keys:
        for k in jax.random.split(kc, steps):
            k_tick, k_step, k_reset = jax.random.split(k, 3)
            tick_keys, step_keys = jax.random.split(k_tick, n), jax.random.split(k_step, n)
            nxt, new_worlds, ends = [], [], []
            for w in range(n):
                out = ref.tick(act_params, states[w], obs[w], tick_keys[w])
                o2, world2, _, term, trunc, _ = step_one(step_keys[w], worlds[w], out.command)
                rec = {"term": bool(term), "trunc": bool(trunc)}
                for name, b in trainer.learners.items():
                    lt = out.trace.learning[name]
                    ticked = bool(lt.ticked) and bool(can_act(jnp.asarray(lt.mask), b.nvec))
                    nt = NodeTrace(jnp.asarray(lt.ticked), jnp.asarray(out.trace.status[
                        index[name]]), jnp.asarray(lt.action), out.trace)
                    # what the node would see at the next tick / in the final state
                    seen_next = views[name](o2, out.state)
                    rec[name] = {
                        "acting": ticked, "obs": np.asarray(lt.obs),
                        "action": np.asarray(lt.action), "mask": np.asarray(lt.mask),
                        "reward": float(b.learner.reward(obs[w], o2, nt)),
                        "extras": jax.tree.map(np.asarray, lt.extras),
                        "final_obs": np.asarray(seen_next[0]),
                    }
                records[w].append(rec)
                states[w] = out.state
                nxt.append(o2)
                new_worlds.append(world2)
                ends.append(rec["term"] or rec["trunc"])
            stack = lambda xs: jax.tree.map(lambda *a: jnp.stack(a), *xs)  # noqa: E731
            done = jnp.asarray(ends)
            obs_b, world_b = reset_done(k_reset, pool, stack(nxt), stack(new_worlds), done)
            obs = [_index(obs_b, w) for w in range(n)]
            worlds = [_index(world_b, w) for w in range(n)]
            for w in range(n):
                if ends[w]:
                    states[w] = trainer.tree.init()
    return records, (carry, pool, chunk_keys)


def _expected(records, name, learner):
    """The transitions the episode rules give, from the whole tick sequence of one world."""
    out = []
    for t, rec in enumerate(records[:-1]):
        r = rec[name]
        if not r["acting"]:
            continue
        nxt = records[t + 1][name]
        mission_end = rec["term"] or rec["trunc"]
        if mission_end:
            terminated = rec["term"] or (rec["trunc"] and not learner.time_limit_bootstraps)
            truncated = not terminated
            next_obs = r["final_obs"]
        elif nxt["acting"]:
            terminated, truncated, next_obs = False, False, nxt["obs"]
        else:
            terminated = learner.not_ticked == "terminal"
            truncated = not terminated
            next_obs = r["final_obs"]  # its view of the next tick's observation
        out.append((t, r, terminated, truncated, next_obs))
    return out


def _check(setup, seed, chunks):
    trainer = make_tree_trainer(setup)
    key = jax.random.key(seed)
    params = trainer.act_params(trainer.init_params(jax.random.key(seed + 1)),
                                {"A": 0.5, "B": 1.0, "Fight": 0.5, "Strike": 1.0})
    records, (carry, pool, chunk_keys) = _reference_ticks(trainer, params, key, chunks)
    run = jax.jit(trainer.rollout.run)
    emitted = []
    for kc in chunk_keys:
        carry, (steps, _) = run(params, carry, pool, kc)
        emitted.append(steps)
    emitted = jax.tree.map(lambda *a: np.concatenate(a), *emitted)
    n_checked = 0
    for name, b in trainer.learners.items():
        e = emitted[name]
        tr = e.transition
        for w in range(len(records)):
            want = _expected(records[w], name, b.learner)
            got_t = [s - 1 for s in range(1, e.valid.shape[0]) if e.valid[s, w]]
            assert got_t == [t for t, *_ in want], f"{name} world {w}: ticks with transitions"
            assert not e.valid[0, w]
            for t, r, terminated, truncated, next_obs in want:
                s = t + 1
                np.testing.assert_allclose(tr.obs[s, w], r["obs"], rtol=1e-6)
                np.testing.assert_array_equal(tr.action[s, w], r["action"])
                np.testing.assert_array_equal(tr.mask[s, w], r["mask"])
                np.testing.assert_allclose(tr.reward[s, w], r["reward"], rtol=1e-5, atol=1e-5)
                assert bool(tr.terminated[s, w]) == terminated, (name, w, t)
                assert bool(tr.truncated[s, w]) == truncated, (name, w, t)
                if not terminated:
                    np.testing.assert_allclose(tr.next_obs[s, w], next_obs, rtol=1e-6)
                for k, v in r["extras"].items():
                    np.testing.assert_allclose(e.extras[k][s, w], v, rtol=1e-4, atol=1e-5)
                n_checked += 1
    return n_checked, records


@pytest.mark.parametrize("not_ticked,bootstraps", [("terminal", True), ("truncate", False)])
def test_toy_rollout_matches_reference_loop(not_ticked, bootstraps):
    n, records = _check(_toy_setup(not_ticked, bootstraps), seed=3, chunks=3)
    assert n > 10
    flat = [rec for world in records for rec in world]
    # the run covers every boundary kind: missions ending both ways, nodes switching off
    assert any(r["term"] for r in flat) and any(r["trunc"] for r in flat)
    assert any(r["A"]["acting"] for r in flat) and any(r["B"]["acting"] for r in flat)


@pytest.mark.slow  # compiles the simulator twice (batched in the scan, unbatched): ~100 s CPU
def test_sim_rollout_matches_reference_loop():
    n, records = _check(_sim_setup(), seed=0, chunks=2)
    flat = [rec for world in records for rec in world]
    assert n > 5
    assert any(r["trunc"] or r["term"] for r in flat)

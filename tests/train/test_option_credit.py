"""Option credit for learning control nodes (semi-MDP Q-learning, issue 16): transitions cut
where a Python reference says on hand-written schedules, and Q-values that converge to the
closed-form semi-MDP values (with per-tick credit, to the per-tick ones)."""

from __future__ import annotations

import gymnasium.spaces as spaces
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbt import (
    FAILURE,
    RUNNING,
    SUCCESS,
    Action,
    Condition,
    Feature,
    LearningControl,
    Sequence,
    act,
)
from train.algos.dqn import DQNConfig
from train.envs.worlds import FunctionalWorlds
from train.nodes.learners import NodeLearner, NodeLearnerError
from train.nodes.trainer import TreeConfig, TreeLearningSetup, make_tree_trainer, train_tree

GAMMA = 0.9
SCALE = 0.1  # the probe learns from scaled rewards, so its Q-values are of order 1
S, R, F = int(SUCCESS), int(RUNNING), int(FAILURE)


# ---------------------------------------------------------------- scripted schedules

def _children():
    def child(j):
        return Action(f"child {j}", lambda obs, bb: act(obs["child_status"], choice=j))
    return [child(0), child(1)]


def _schedule_tree():
    script = [Condition(f"script {j}?", lambda obs, bb, j=j: obs["script"] == j) for j in (0, 1)]
    pick = LearningControl("Pick", _children(),
                           observation=[Feature("w", lambda obs, bb: obs["w"].reshape(1),
                                                spaces.Box(-np.inf, np.inf, (1,)))],
                           masks=script)
    return Sequence([Condition("tick me?", lambda obs, bb: obs["tick_me"]), pick])


def _schedule_world(rows):
    """World index w walks a schedule of rows (tick_me, choice, child status, reward,
    terminated, truncated); a mission's end restarts it at row 0."""
    table = {k: jnp.asarray([r[i] for r in rows]) for i, k in
             enumerate(("tick_me", "script", "child_status", "r", "term", "trunc"))}

    def obs_of(w):
        return {"w": w.astype(jnp.float32), "tick_me": table["tick_me"][w].astype(bool),
                "script": table["script"][w], "child_status": table["child_status"][w],
                "r": table["r"][w].astype(jnp.float32)}

    def reset(key):
        w = jnp.zeros((), jnp.int32)
        return obs_of(w), w

    def step(key, w, command):
        term, trunc = table["term"][w].astype(bool), table["trunc"][w].astype(bool)
        after = jnp.minimum(w + 1, len(rows) - 1)  # the final observation when the mission ends
        return obs_of(after), jnp.where(term | trunc, 0, after), term, trunc

    return FunctionalWorlds(reset, step, {"choice": jnp.zeros((), jnp.int32)},
                            time_limit=10_000)


def reference_transitions(rows, n_ticks, not_ticked="terminal"):
    """What option credit emits for a schedule over `n_ticks` ticks (the world stays on its
    last row): (start row, action, return, discount, next row, terminated, truncated), from the
    textbook definition; the last tick's transition is still pending at the end."""
    last = len(rows) - 1
    out, opt, prev, w = [], None, None, 0
    for _ in range(n_ticks):
        row = rows[w]
        acting = bool(row[0])
        if prev is not None:  # the option's last tick so far was at row `prev`
            p = rows[prev]
            ended = bool(p[4] or p[5])
            ret, disc = opt["ret"] + opt["disc"] * p[3], opt["disc"] * GAMMA
            if p[2] == R and not ended and acting and row[1] == opt["action"]:
                opt.update(ret=ret, disc=disc)
            else:
                cut = not ended and not acting
                terminated = bool(p[4]) or (cut and not_ticked == "terminal")
                truncated = (bool(p[5]) and not p[4]) or (cut and not_ticked == "truncate")
                out.append((opt["start"], opt["action"], ret, disc, min(prev + 1, last),
                            terminated, truncated))
                opt = None
        if acting and opt is None:
            opt = {"start": w, "action": row[1], "ret": 0.0, "disc": 1.0}
        if not acting:
            opt = None
        prev = w if acting else None
        w = 0 if (row[4] or row[5]) else min(w + 1, last)
    return out


SCHEDULES = {
    # tick_me, choice, child status, reward, terminated, truncated
    "child returns": [(1, 1, R, 1.0, 0, 0), (1, 1, R, 2.0, 0, 0), (1, 1, S, 4.0, 0, 0),
                      (1, 0, S, 8.0, 0, 0), (1, 1, F, 16.0, 0, 0), (1, 0, R, 1.0, 0, 0),
                      (1, 0, S, 1.0, 0, 0), (1, 1, R, 0.0, 0, 0)],
    "not ticked": [(1, 1, R, 1.0, 0, 0), (1, 1, R, 2.0, 0, 0), (0, 1, R, 0.0, 0, 0),
                   (1, 1, R, 3.0, 0, 0), (1, 1, S, 5.0, 0, 0), (1, 0, R, 0.0, 0, 0)],
    "re-choice": [(1, 1, R, 1.0, 0, 0), (1, 0, R, 2.0, 0, 0), (1, 0, R, 3.0, 0, 0),
                  (1, 1, R, 4.0, 0, 0), (1, 1, S, 1.0, 0, 0), (1, 0, S, 0.0, 0, 0)],
    "mission ends": [(1, 1, R, 1.0, 0, 0), (1, 1, R, 2.0, 0, 1), (1, 1, R, 9.0, 0, 0),
                     (1, 1, R, 9.0, 1, 0), (1, 0, S, 9.0, 0, 0)],
}


@pytest.mark.parametrize("name", list(SCHEDULES))
@pytest.mark.parametrize("not_ticked", ["terminal", "truncate"])
def test_option_transitions_match_the_reference(name, not_ticked):
    rows = SCHEDULES[name]
    world = _schedule_world(rows)
    learner = NodeLearner(DQNConfig(gamma=GAMMA, widths=(4,), learning_starts=10**6,
                                    buffer_size=64, batch_size=4),
                          reward=lambda obs, nxt, node: obs["r"], credit="option",
                          not_ticked=not_ticked)
    n_ticks = len(rows) + 1
    setup = TreeLearningSetup(_schedule_tree(), world, {"Pick": learner},
                              TreeConfig(num_worlds=1, rollout_steps=n_ticks,
                                         total_steps=n_ticks, updates_per_call=1, pool_size=1))
    trainer = make_tree_trainer(setup)
    state = trainer.init(jax.random.key(0))
    params = trainer.act_params(state.params)
    _, (emitted, _) = trainer.rollout.run(params, state.carry, state.pool, jax.random.key(1))
    steps = jax.tree.map(lambda x: np.asarray(x)[:, 0], emitted["Pick"])
    tr = steps.transition
    got = [(int(round(float(tr.obs[t][0]))), int(tr.action[t]), float(tr.reward[t]),
            float(tr.discount[t]), int(round(float(tr.next_obs[t][0]))),
            bool(tr.terminated[t]), bool(tr.truncated[t]))
           for t in np.flatnonzero(steps.valid)]
    want = reference_transitions(rows, n_ticks, not_ticked)
    assert len(got) == len(want), (got, want)
    for g, w in zip(got, want, strict=True):
        assert g[:2] == w[:2] and g[4:] == w[4:], (g, w)
        np.testing.assert_allclose(g[2:4], w[2:4], rtol=1e-6)


def test_option_credit_needs_dqn():
    from train.algos.ppo import PPOConfig

    with pytest.raises(NodeLearnerError, match="needs a DQNConfig"):
        NodeLearner(PPOConfig(), reward=lambda o, n, t: 0.0, credit="option")
    with pytest.raises(NodeLearnerError, match="credit must be one of"):
        NodeLearner(DQNConfig(), reward=lambda o, n, t: 0.0, credit="episode")


# ---------------------------------------------------------------- convergence


def _probe(credit: str):
    """One hidden state: child A succeeds at once with reward 1; child B runs 10 ticks (A is
    masked meanwhile) and pays 12 on its last. Option credit: Q(A) = 1 / (1 - g), Q(B) =
    12 g^9 + g^10 Q(A); per-tick credit sees B's ticks aliased: Q(B) = 1.2 + g V, Q(A) =
    1 + g V with V = Q(B)."""
    def child_a(obs, bb):
        return act(SUCCESS, choice=0)

    def child_b(obs, bb):
        return act(jnp.where(obs["progress"] == 9, SUCCESS, RUNNING), choice=1)

    pick = LearningControl("Pick", [Action("A", child_a), Action("B", child_b)],
                           observation=[Feature("one", lambda obs, bb: jnp.ones((1,)),
                                                spaces.Box(-np.inf, np.inf, (1,)))],
                           masks=[Condition("idle?", lambda obs, bb: obs["progress"] == 0),
                                  None])

    def reset(key):
        p = jnp.zeros((), jnp.int32)
        return {"progress": p}, p

    def step(key, p, command):
        nxt = jnp.where(command["choice"] == 1, (p + 1) % 10, 0)
        return {"progress": nxt}, nxt, jnp.asarray(False), jnp.asarray(False)

    world = FunctionalWorlds(reset, step, {"choice": jnp.zeros((), jnp.int32)}, time_limit=100)

    def reward(obs, nxt, node):
        return jnp.where(node.action == 0, 1.0,
                         jnp.where(node.status == SUCCESS, 12.0, 0.0)).astype(jnp.float32)

    algo = DQNConfig(gamma=GAMMA, widths=(16,), learning_rate=3e-3, batch_size=256,
                     buffer_size=8192, learning_starts=512, gradient_steps=8,
                     target_update_interval=256, exploration_fraction=0.0,
                     exploration_initial_eps=0.5, exploration_final_eps=0.5, huber_delta=None,
                     double_q=False, dueling=False)
    config = TreeConfig(num_worlds=32, rollout_steps=8, total_steps=32 * 8 * 300,
                        updates_per_call=50, pool_size=8)
    learner = NodeLearner(algo, reward, credit=credit, reward_scale=SCALE)
    return TreeLearningSetup(pick, world, {"Pick": learner}, config)


def _q_values(result):
    trainer = result.trainer
    net = trainer.learners["Pick"].network
    return np.asarray(net.apply(result.params["Pick"], jnp.ones((1,), jnp.float32))) / SCALE


@pytest.mark.parametrize("credit", ["option", "tick"])
def test_q_values_converge_to_the_closed_form(credit):
    g = GAMMA
    if credit == "option":
        qa = 1.0 / (1.0 - g)
        want = np.asarray([qa, 12.0 * g**9 + g**10 * qa])
    else:
        v = 1.2 / (1.0 - g)
        want = np.asarray([1.0 + g * v, v])
    result = train_tree(_probe(credit), jax.random.key(0), progress=False)
    q = _q_values(result)
    np.testing.assert_allclose(q, want, rtol=0.06)
    assert int(np.argmax(q)) == int(np.argmax(want))  # option credit picks A, per-tick B

"""Unit tests of the compiled tick, node kind by node kind, against hand-worked outcomes."""

from __future__ import annotations

import gymnasium.spaces as spaces
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbt as bt
from jaxbt.reference import reference

S, F, R = int(bt.SUCCESS), int(bt.FAILURE), int(bt.RUNNING)
OBS = dict(s=jnp.int32(1), t=jnp.int32(1), u=jnp.int32(1), flag=jnp.bool_(False),
           v=jnp.float32(0.0), k=jnp.int32(0))
COMMAND = dict(forward=jnp.int32(-2), strafe=jnp.int32(-2), turn=jnp.float32(0.0))


def obs(**kw):
    return {k: jnp.asarray(kw.get(k, v), v.dtype) for k, v in OBS.items()}


def status_of(key: str, name: str | None = None, **cmd) -> bt.Action:
    """An action returning obs[key] as its status and writing `cmd`."""
    return bt.Action(name or f"return {key}", lambda o, b: bt.act(o[key], **cmd))


FLAG = bt.Condition("flag?", lambda o, b: o["flag"])


def run(tree: bt.Node, steps: list[dict], blackboard=(), policies=None, params=None):
    """Tick eagerly through `steps` (obs overrides), checking each tick against the reference;
    returns the outputs."""
    compiled = bt.compile(tree, obs=OBS, command=COMMAND, blackboard=blackboard,
                          policies=policies)
    ref = reference(compiled)
    state = compiled.init(jax.random.key(0))
    outs = []
    for t, step in enumerate(steps):
        key = jax.random.key(t)
        out = compiled.tick(params, state, obs(**step), key)
        want = ref.tick(params, state, {k: np.asarray(v) for k, v in obs(**step).items()}, key)
        assert int(out.status) == int(want.status)
        np.testing.assert_array_equal(out.trace.status, want.trace.status)
        outs.append(out)
        state = out.state
    return compiled, outs


def statuses(outs) -> list[int]:
    return [int(o.status) for o in outs]


@pytest.mark.parametrize("cls", bt.nodes.STATUS_MAPS)
def test_status_maps_follow_their_table(cls) -> None:
    _, outs = run(cls(status_of("s")), [dict(s=S), dict(s=F), dict(s=R)])
    assert statuses(outs) == [int(cls.table.get(x, x)) for x in (S, F, R)]


def test_inverter_and_force_decorators_hand_worked() -> None:
    steps = [dict(s=S), dict(s=F), dict(s=R)]
    assert statuses(run(bt.Inverter(status_of("s")), steps)[1]) == [F, S, R]
    assert statuses(run(bt.ForceSuccess(status_of("s")), steps)[1]) == [S, S, R]
    assert statuses(run(bt.ForceFailure(status_of("s")), steps)[1]) == [F, F, R]


def test_reactive_sequence_restarts_and_memory_sequence_resumes() -> None:
    def tree(memory):
        return bt.Sequence([FLAG, status_of("s", "a1"), status_of("t", "a2")], memory=memory)
    steps = [dict(flag=True, s=R), dict(flag=False, s=S, t=R), dict(flag=False, s=S, t=S)]
    compiled, reactive = run(tree(False), steps)
    assert statuses(reactive) == [R, F, F]
    _, memory = run(tree(True), steps)
    # tick 1 resumes at a1 (skipping the failed flag), a1 succeeds, a2 runs; tick 2 finishes
    assert statuses(memory) == [R, R, S]
    a1 = compiled.index("root/1:a1")
    assert [bool(o.trace.ticked[a1]) for o in memory] == [True, True, False]
    assert [bool(o.trace.ticked[0 + 1]) for o in memory] == [True, False, False]


def test_memory_fallback_resumes_at_running_child() -> None:
    tree = bt.Fallback([FLAG, status_of("s", "a1"), status_of("t", "a2")], memory=True)
    steps = [dict(flag=False, s=F, t=R), dict(flag=True, s=S, t=S), dict(flag=True)]
    _, outs = run(tree, steps)
    # tick 0: flag fails, a1 fails, a2 runs; tick 1 resumes at a2 (flag not checked): SUCCESS;
    # tick 2 starts afresh: flag succeeds
    assert statuses(outs) == [R, S, S]
    assert [bool(o.trace.ticked[1]) for o in outs] == [True, False, True]


@pytest.mark.parametrize("m, expected", [(1, S), (2, R), (3, F)])
def test_parallel_threshold_algorithm_3(m: int, expected: int) -> None:
    # one success, one failure, one running: >= M successes -> S; > N-M failures -> F
    tree = bt.Parallel([status_of("s"), status_of("t"), status_of("u")], threshold=m)
    _, outs = run(tree, [dict(s=S, t=F, u=R)])
    assert statuses(outs) == [expected]


def test_repeat_retry_timeout_counts() -> None:
    assert statuses(run(bt.Repeat(status_of("s"), 2), [dict(s=S)] * 3)[1]) == [R, S, R]
    assert statuses(run(bt.Repeat(status_of("s"), 2), [dict(s=S), dict(s=F)])[1]) == [R, F]
    assert statuses(run(bt.Retry(status_of("s"), 2), [dict(s=F)] * 3)[1]) == [R, F, R]
    assert statuses(run(bt.Retry(status_of("s"), 3), [dict(s=F), dict(s=S)])[1]) == [R, S]
    assert statuses(run(bt.Timeout(status_of("s"), 2), [dict(s=R)] * 3)[1]) == [R, F, R]
    assert statuses(run(bt.Timeout(status_of("s"), 2), [dict(s=R), dict(s=S)])[1]) == [R, S]


def test_halting_resets_a_counter() -> None:
    """A Repeat that is not ticked (its guard failed) starts counting afresh."""
    tree = bt.Sequence([FLAG, bt.Repeat(status_of("s"), 2)])
    steps = [dict(flag=True, s=S), dict(flag=False), dict(flag=True, s=S), dict(flag=True, s=S)]
    assert statuses(run(tree, steps)[1]) == [R, F, R, S]


def test_timeout_halts_its_running_memory_child() -> None:
    child = bt.Sequence([status_of("s", "a1"), status_of("t", "a2")], memory=True)
    tree = bt.Timeout(child, 2)
    steps = [dict(s=S, t=R), dict(s=S, t=R), dict(s=F, t=R)]
    # tick 1 times out (FAILURE) and halts the sequence, so tick 2 restarts at a1, which fails
    assert statuses(run(tree, steps)[1]) == [R, F, F]


def test_guard_ticks_child_only_while_condition_holds() -> None:
    compiled, outs = run(bt.Guard(FLAG, status_of("s", "child")),
                         [dict(flag=True, s=R), dict(flag=False, s=S), dict(flag=True, s=S)])
    assert statuses(outs) == [R, F, S]
    child = compiled.index("root/1:child")
    assert [bool(o.trace.ticked[child]) for o in outs] == [True, False, True]


def test_commands_compose_left_to_right_and_untouched_fields_keep_template() -> None:
    tree = bt.Parallel([bt.Action("fwd", lambda o, b: bt.act(bt.SUCCESS, forward=1)),
                        bt.Action("back", lambda o, b: bt.act(bt.SUCCESS, forward=-1, strafe=1))])
    out = run(tree, [{}])[1][0]
    assert int(out.command["forward"]) == -1 and int(out.command["strafe"]) == 1
    assert float(out.command["turn"]) == 0.0
    tree = bt.Sequence([status_of("s", "first", forward=1), bt.Action(
        "second", lambda o, b: bt.act(bt.SUCCESS, forward=0, turn=30.0))])
    outs = run(tree, [dict(s=S), dict(s=R)])[1]
    assert [int(o.command["forward"]) for o in outs] == [0, 1]
    assert [float(o.command["turn"]) for o in outs] == [30.0, 0.0]


def test_blackboard_forget_after_k_ticks_and_read_after_write() -> None:
    entry = bt.Entry("seen", (), jnp.float32, -1.0, forget_after=3)
    set_now = bt.Condition("set now?", lambda o, b: o["flag"])
    tree = bt.Parallel([
        bt.Fallback([bt.Inverter(set_now), bt.Remember("seen", lambda o, b: o["v"])]),
        bt.Condition("reads back?", lambda o, b: b.known("seen") & (b["seen"] == o["v"])),
    ], threshold=1)
    steps = [dict(flag=True, v=7.0)] + [dict(flag=False, v=7.0)] * 4
    compiled, outs = run(tree, steps, blackboard=[entry])
    # set during tick 0: known during ticks 0, 1, 2 and forgotten from tick 3
    assert [bool(o.state.known["seen"]) for o in outs] == [True, True, True, False, False]
    assert [int(o.trace.status[compiled.index("root/1:reads back?")]) for o in outs] == \
        [S, S, S, F, F]
    assert float(outs[-1].state.blackboard["seen"]) == 7.0  # forgetting keeps the last value
    assert [int(o.state.age["seen"]) for o in outs[:3]] == [0, 1, 2]


def test_forget_and_is_known_nodes() -> None:
    entry = bt.Entry("where", (2,), jnp.int32, 0)
    tree = bt.Sequence([
        bt.Remember("where", lambda o, b: jnp.stack([o["k"], o["k"] + 1])),
        bt.IsKnown("where"),
        bt.Fallback([bt.Inverter(FLAG), bt.Forget("where")]),
        bt.Inverter(bt.IsKnown("where")),
    ])
    _, outs = run(tree, [dict(k=4, flag=False), dict(k=5, flag=True)], blackboard=[entry])
    assert statuses(outs) == [F, S]
    assert outs[1].state.blackboard["where"].tolist() == [5, 6]
    assert not bool(outs[1].state.known["where"])


def test_action_writes_blackboard_entry() -> None:
    entry = bt.Entry("count", (), jnp.int32, 0)
    tree = bt.Action("inc", lambda o, b: bt.act(bt.SUCCESS, bb={"count": b["count"] + 1}))
    outs = run(tree, [{}] * 3, blackboard=[entry])[1]
    assert [int(o.state.blackboard["count"]) for o in outs] == [1, 2, 3]


def test_paths_follow_the_contract() -> None:
    tree = bt.Sequence([FLAG, bt.Fallback([FLAG, status_of("s", "move forward")])])
    compiled = bt.compile(tree, obs=OBS, command=COMMAND)
    assert [n.path for n in compiled.nodes] == [
        "root", "root/0:flag?", "root/1:Fallback", "root/1:Fallback/0:flag?",
        "root/1:Fallback/1:move forward"]
    assert compiled.nodes[2].children == (3, 4) and compiled.nodes[4].parent == 2


# ---------------------------------------------------------------- learning nodes

def _actions(n: int) -> list[bt.Action]:
    return [bt.Action(f"a{j}", lambda o, b, j=j: bt.act(bt.SUCCESS, forward=j)) for j in range(n)]


def test_default_policy_never_picks_a_masked_action() -> None:
    masks = [None, bt.Condition("never", lambda o, b: ~o["flag"] & o["flag"]), FLAG]
    node = bt.LearningAction("pick", _actions(3), observation=[FLAG], masks=masks)
    compiled = bt.compile(node, obs=OBS, command=COMMAND)
    keys = jax.random.split(jax.random.key(1), 512)
    tick = jax.jit(jax.vmap(lambda k: compiled.tick(None, compiled.init(), obs(flag=False), k)))
    out = tick(keys)
    actions = np.asarray(out.trace.learning["pick"].action)
    assert set(actions.tolist()) == {0}  # only a0 is unmasked when flag is false
    out = jax.jit(jax.vmap(lambda k: compiled.tick(None, compiled.init(), obs(flag=True), k)))(
        keys)
    actions = np.asarray(out.trace.learning["pick"].action)
    assert set(actions.tolist()) == {0, 2}
    np.testing.assert_array_equal(out.command["forward"], actions)


def test_all_masked_learning_node_fails_without_ticking() -> None:
    masks = [FLAG, FLAG]
    node = bt.LearningControl("ctl", _actions(2), observation=[FLAG], masks=masks)
    compiled, outs = run(node, [dict(flag=False)])
    assert statuses(outs) == [F]
    assert np.asarray(outs[0].trace.ticked).tolist() == [True, False, False]
    assert int(outs[0].command["forward"]) == -2


def test_supplied_policy_gets_params_obs_and_mask() -> None:
    seen = {}

    def policy(params, obs_vec, mask, key):
        seen["mask"] = mask
        return jnp.int32(params["choice"]), {"logit": obs_vec.sum()}

    features = [FLAG, bt.Feature("k", lambda o, b: o["k"], spaces.Discrete(3)),
                bt.Feature("v", lambda o, b: o["v"], spaces.Box(0.0, 10.0, shape=()))]
    node = bt.LearningControl(
        "ctl", [status_of("s", "c0"), status_of("t", "c1")], observation=features)
    params = {"ctl": {"choice": 1}}
    compiled, outs = run(node, [dict(flag=True, k=2, v=5.0, s=S, t=R)],
                         policies={"ctl": policy}, params=params)
    lt = outs[0].trace.learning["ctl"]
    np.testing.assert_allclose(lt.obs, [0, 1, 0, 0, 1, 0.0])
    assert int(lt.action) == 1 and bool(lt.ticked)
    assert float(lt.extras["logit"]) == pytest.approx(2.0)
    assert statuses(outs) == [R]  # the chosen child's status
    assert np.asarray(outs[0].trace.ticked).tolist() == [True, False, True]
    assert bt.observation_space(node).shape == (6,)
    assert bt.action_space(node) == spaces.Discrete(2)


def test_multi_discrete_learning_action_composes_groups_left_to_right() -> None:
    groups = [[bt.Action("fwd", lambda o, b: bt.act(bt.SUCCESS, forward=1)),
               bt.Action("run", lambda o, b: bt.act(bt.RUNNING, forward=5))],
              [bt.Action("left", lambda o, b: bt.act(bt.SUCCESS, forward=3, strafe=-1))]]
    node = bt.LearningAction("multi", groups, observation=[FLAG])

    def policy(params, obs_vec, mask, key):
        return jnp.array(params, jnp.int32), {}

    compiled = bt.compile(node, obs=OBS, command=COMMAND, policies={"multi": policy})
    assert bt.action_space(node) == spaces.MultiDiscrete([2, 1])
    out = compiled.tick({"multi": [1, 0]}, compiled.init(), obs(), jax.random.key(0))
    assert int(out.status) == R  # one group running, none failed
    assert int(out.command["forward"]) == 3 and int(out.command["strafe"]) == -1
    out = compiled.tick({"multi": [0, 0]}, compiled.init(), obs(), jax.random.key(0))
    assert int(out.status) == S


def test_unticked_learning_node_is_marked_in_trace() -> None:
    node = bt.LearningAction("pick", _actions(2), observation=[FLAG])
    tree = bt.Sequence([FLAG, node])
    _, outs = run(tree, [dict(flag=False), dict(flag=True)])
    assert [bool(o.trace.learning["pick"].ticked) for o in outs] == [False, True]


def test_same_key_same_choice_and_jit_equals_eager() -> None:
    node = bt.LearningAction("pick", _actions(4), observation=[FLAG])
    compiled = bt.compile(node, obs=OBS, command=COMMAND)
    key = jax.random.key(7)
    a = compiled.tick(None, compiled.init(), obs(), key)
    b = jax.jit(compiled.tick)(None, compiled.init(), obs(), key)
    assert int(a.trace.learning["pick"].action) == int(b.trace.learning["pick"].action)
    assert int(a.command["forward"]) == int(b.command["forward"])


def test_flatten_observation_scales_box_and_one_hots_discrete() -> None:
    node = bt.LearningAction("n", _actions(1), observation=[
        bt.Feature("d", lambda o, b: o["k"], spaces.Discrete(3, start=1)),
        bt.Feature("box", lambda o, b: o["v"], spaces.Box(-2.0, 2.0, shape=())),
        bt.Feature("free", lambda o, b: o["v"], spaces.Box(-np.inf, np.inf, shape=()))])
    vec = bt.flatten_observation(node, [jnp.int32(2), jnp.float32(1.0), jnp.float32(9.0)])
    np.testing.assert_allclose(vec, [0, 1, 0, 0.5, 9.0])
    space = bt.observation_space(node)
    assert space.shape == (5,) and space.high[3] == 1.0 and np.isinf(space.high[4])


def test_learning_control_with_memory_holds_a_running_choice() -> None:
    """memory=True: the child left RUNNING is ticked again whatever the policy says, until it
    returns, is masked (k == 1 masks child 0) or the node is halted (u == 0)."""
    def policy(params, obs_vec, mask, key):  # child 1 when the flag is up or child 0 masked
        return jnp.where((obs_vec[1] > 0) | ~mask[0], 1, 0).astype(jnp.int32), {}

    ctl = bt.LearningControl(
        "ctl", [status_of("s", "c0", forward=0), status_of("t", "c1", forward=1)],
        observation=[FLAG], memory=True,
        masks=[bt.Condition("k != 1?", lambda o, b: o["k"] != 1), None])
    tree = bt.Sequence([bt.Condition("u?", lambda o, b: o["u"] == 1), ctl])
    steps = [dict(flag=False, s=R), dict(flag=True, s=R), dict(flag=True, s=S),
             dict(flag=True, t=R), dict(flag=False, t=R, u=0), dict(flag=False, s=R),
             dict(flag=False, s=R, k=1, t=R), dict(flag=True, t=S)]
    _, outs = run(tree, steps, policies={"ctl": policy})
    chosen = [int(o.trace.learning["ctl"].action) for o in outs[:4]] + [
        int(o.trace.learning["ctl"].action) for o in outs[5:]]
    # held through the RUNNING ticks; a new choice after SUCCESS, after a halt and when masked
    assert chosen == [0, 0, 0, 1, 0, 1, 1]
    assert [int(o.command["forward"]) for o in outs[:4]] == [0, 0, 0, 1]
    assert [int(o.state.cursor[0]) for o in outs] == [1, 1, 0, 2, 0, 1, 2, 0]

"""Bad input to the compiler and the tick: clear errors naming the node's path, and out-of-range
values counted in the trace instead of passing silently."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbt as bt
from jaxbt.errors import (
    ActionOutputError,
    CyclicTreeError,
    LearningNodeError,
    TreeDepthError,
)
from jaxbt.guards import MAX_DEPTH
from jaxbt.reference import reference

OBS = {"flag": jnp.bool_(True), "status": jnp.int32(1), "choice": jnp.int32(0)}
COMMAND = {"forward": jnp.int32(0)}
FLAG = bt.Condition("flag?", lambda o, b: o["flag"])


def forward(status: int = bt.SUCCESS, name: str = "forward") -> bt.Action:
    return bt.Action(name, lambda o, b: bt.act(status, forward=1))


def traced_status(name: str = "traced") -> bt.Action:
    return bt.Action(name, lambda o, b: bt.act(o["status"], forward=2))


def batch(**values: object) -> dict:
    """A batch of observations: the given fields per world, the rest of OBS broadcast."""
    n = len(next(iter(values.values())))
    out = {k: jnp.broadcast_to(v, (n,)) for k, v in OBS.items()}
    return {**out, **{k: jnp.asarray(v) for k, v in values.items()}}


def tick_batch(tree: bt.CompiledTree, obs: dict, params: object = None) -> bt.TickOut:
    n = next(iter(obs.values())).shape[0]
    keys = jax.random.split(jax.random.key(0), n)
    states = jax.vmap(tree.init)(keys)
    return jax.jit(jax.vmap(tree.tick, in_axes=(None, 0, 0, 0)))(params, states, obs, keys)


# ---------------------------------------------------------------- statuses


@pytest.mark.parametrize("status", [9, 0, -1, np.int32(4)])
def test_constant_status_out_of_range_is_refused_at_compile_time(status) -> None:
    tree = bt.Sequence([FLAG, bt.Fallback([FLAG, forward(status, "bad move")])])
    with pytest.raises(ActionOutputError, match=r"root/1:Fallback/1:bad move: returns status"):
        bt.compile(tree, obs=OBS, command=COMMAND)


@pytest.mark.parametrize("table", [False, True])
def test_traced_status_out_of_range_is_failure_and_counted(table: bool) -> None:
    tree = bt.Fallback([bt.Inverter(FLAG), traced_status(), forward(name="after")])
    compiled = bt.compile(tree, obs=OBS, command=COMMAND, table=table)
    assert (compiled.table is not None) == table
    statuses = jnp.asarray([1, 2, 3, 7, 0, 7, -4, 2], jnp.int32)
    out = tick_batch(compiled, batch(flag=jnp.ones(8, bool), status=statuses))
    bad = ~np.isin(np.asarray(statuses), [1, 2, 3])
    i = compiled.index("root/1:traced")
    np.testing.assert_array_equal(np.asarray(out.trace.invalid)[:, i], bad)
    assert int(np.asarray(out.trace.invalid).sum()) == int(bad.sum()) == 4
    trace_status = np.asarray(out.trace.status)[:, i]
    np.testing.assert_array_equal(trace_status[bad], bt.FAILURE)  # then "after" is ticked
    assert np.asarray(out.trace.ticked)[bad, compiled.index("root/2:after")].all()
    assert not np.asarray(out.trace.invalid)[~bad].any()


def test_unticked_action_with_a_bad_status_is_not_counted() -> None:
    tree = bt.Sequence([FLAG, traced_status()])
    compiled = bt.compile(tree, obs=OBS, command=COMMAND)
    out = tick_batch(compiled, batch(flag=jnp.asarray([False, True]), status=jnp.asarray([7, 7])))
    assert np.asarray(out.trace.invalid).sum(axis=1).tolist() == [0, 1]


def test_reference_counts_the_same_invalid_nodes() -> None:
    tree = bt.Fallback([bt.Inverter(FLAG), traced_status()])
    compiled = bt.compile(tree, obs=OBS, command=COMMAND)
    for s in (1, 7):
        obs = {**OBS, "status": jnp.int32(s)}
        got = compiled.tick(None, compiled.init(), obs)
        want = reference(compiled).tick(None, compiled.init(), jax.tree.map(np.asarray, obs))
        np.testing.assert_array_equal(got.trace.invalid, want.trace.invalid)
        np.testing.assert_array_equal(got.trace.status, want.trace.status)


# ---------------------------------------------------------------- learning nodes


def _choose(params, obs_vec, mask, key):
    return jnp.asarray(params["choice"], jnp.int32), {}


@pytest.mark.parametrize("multi", [False, True])
def test_policy_action_out_of_range_is_failure_and_counted(multi: bool) -> None:
    acts = [forward(name=f"a{j}") for j in range(3)]
    if multi:
        node = bt.LearningAction("pick", [acts[:2], acts[2:]], observation=[FLAG])

        def policy(params, obs_vec, mask, key):
            return jnp.stack([jnp.asarray(params["choice"], jnp.int32), jnp.int32(0)]), {}
    else:
        node = bt.LearningAction("pick", acts, observation=[FLAG])
        policy = _choose
    compiled = bt.compile(node, obs=OBS, command=COMMAND, policies={"pick": policy})
    choices = jnp.asarray([0, 1, 5, -1, 2, 3], jnp.int32)
    n = 2 if multi else 3
    keys = jax.random.split(jax.random.key(0), choices.shape[0])

    def one(choice, key):
        return compiled.tick({"pick": {"choice": choice}}, compiled.init(), OBS, key)

    out = jax.jit(jax.vmap(one))(choices, keys)
    bad = ~((np.asarray(choices) >= 0) & (np.asarray(choices) < n))
    np.testing.assert_array_equal(np.asarray(out.trace.invalid)[:, 0], bad)
    assert int(np.asarray(out.trace.invalid).sum()) == int(bad.sum())
    np.testing.assert_array_equal(np.asarray(out.status)[bad], bt.FAILURE)
    ref = reference(compiled)
    for c in (1, 5):
        params = {"pick": {"choice": jnp.int32(c)}}
        want = ref.tick(params, compiled.init(), jax.tree.map(np.asarray, OBS), keys[0])
        got = compiled.tick(params, compiled.init(), OBS, keys[0])
        np.testing.assert_array_equal(got.trace.invalid, want.trace.invalid)
        np.testing.assert_array_equal(got.trace.ticked, want.trace.ticked)
        assert int(got.status) == int(want.status)


def test_params_missing_a_supplied_policys_entry_are_refused() -> None:
    node = bt.LearningAction("pick", [forward(name="a0"), forward(name="a1")],
                             observation=[FLAG])
    tree = bt.Sequence([FLAG, node])
    compiled = bt.compile(tree, obs=OBS, command=COMMAND, policies={"pick": _choose})
    with pytest.raises(LearningNodeError, match=r"root/1:pick: params has no entry 'pick'"):
        compiled.tick({"other": {}}, compiled.init(), OBS, jax.random.key(0))
    with pytest.raises(LearningNodeError, match=r"root/1:pick: params must be None or a mapping"):
        compiled.tick([{"choice": 0}], compiled.init(), OBS, jax.random.key(0))
    with pytest.raises(LearningNodeError, match=r"root/1:pick: policy failed on params\['pick'\]"):
        compiled.tick({"pick": (1, 2)}, compiled.init(), OBS, jax.random.key(0))
    out = compiled.tick({"pick": {"choice": 1}}, compiled.init(), OBS, jax.random.key(0))
    assert int(out.trace.learning["pick"].action) == 1


def test_default_policies_need_no_params_entry() -> None:
    node = bt.LearningAction("pick", [forward(name="a0"), forward(name="a1")],
                             observation=[FLAG])
    compiled = bt.compile(node, obs=OBS, command=COMMAND)
    for params in (None, {}, {"unrelated": 1}):
        out = compiled.tick(params, compiled.init(), OBS, jax.random.key(0))
        assert int(out.trace.learning["pick"].action) in (0, 1)
        assert not np.asarray(out.trace.invalid).any()


# ---------------------------------------------------------------- tree shape


def chain(depth: int) -> bt.Node:
    node: bt.Node = forward()
    for _ in range(depth):
        node = bt.Sequence([FLAG, node])
    return node


def test_a_tree_deeper_than_the_limit_is_refused_with_its_path() -> None:
    for depth in (MAX_DEPTH + 1, 700):
        with pytest.raises(TreeDepthError, match=rf"deeper than {MAX_DEPTH} levels") as err:
            bt.compile(chain(depth), obs=OBS, command=COMMAND)
        assert err.value.path.startswith("root/1:Sequence/1:Sequence")
    with pytest.raises(TreeDepthError):
        bt.iter_nodes(chain(700))


def test_a_tree_at_the_depth_limit_compiles_and_ticks_jitted() -> None:
    compiled = bt.compile(chain(MAX_DEPTH), obs=OBS, command=COMMAND)
    out = tick_batch(compiled, batch(flag=jnp.asarray([True, False])))
    assert np.asarray(out.status).tolist() == [bt.SUCCESS, bt.FAILURE]
    assert int(np.asarray(out.command["forward"])[0]) == 1
    want = reference(compiled).tick(None, compiled.init(), jax.tree.map(np.asarray, OBS))
    assert int(want.status) == bt.SUCCESS


def test_a_node_containing_itself_is_refused_with_its_path() -> None:
    inner = bt.Sequence([FLAG, forward()], name="loop")
    tree = bt.Fallback([bt.Inverter(FLAG), inner])
    object.__setattr__(inner, "children", (FLAG, inner))  # mutated after it was built
    with pytest.raises(CyclicTreeError, match=r"root/1:loop/1:loop: the node 'loop' contains"):
        bt.compile(tree, obs=OBS, command=COMMAND)
    with pytest.raises(CyclicTreeError):
        bt.iter_nodes(tree)
    deco = bt.Inverter(FLAG)
    object.__setattr__(deco, "child", deco)
    with pytest.raises(CyclicTreeError, match=r"^root/0:Inverter: "):
        bt.compile(deco, obs=OBS, command=COMMAND)


def test_a_shared_node_is_not_a_cycle() -> None:
    shared = forward(name="shared")
    compiled = bt.compile(bt.Sequence([shared, bt.Sequence([FLAG, shared])]), obs=OBS,
                          command=COMMAND)
    assert compiled.paths[-1] == "root/1:Sequence/1:shared"


# ---------------------------------------------------------------- table or scalar tick


def test_the_tick_form_is_chosen_from_the_tree_when_compiled() -> None:
    entry = bt.Entry("seen", (), jnp.bool_)
    writes = bt.Action("note", lambda o, b: bt.act(bt.SUCCESS, bb={"seen": o["flag"]}))
    plain = bt.compile(bt.Sequence([FLAG, forward()]), obs=OBS, command=COMMAND, table=True)
    assert plain.table is not None
    with_bb = bt.compile(bt.Sequence([FLAG, writes, forward()]), obs=OBS, command=COMMAND,
                         blackboard=[entry], table=True)
    assert with_bb.table is None  # decided by compile, not by an exception while tracing
    out = with_bb.tick(None, with_bb.init(), OBS)
    assert bool(out.state.known["seen"]) and int(out.status) == bt.SUCCESS

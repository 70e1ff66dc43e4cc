"""Bad trees are refused when built or compiled, with an error naming the culprit's path."""

from __future__ import annotations

import gymnasium.spaces as spaces
import jax.numpy as jnp
import pytest

import jaxbt as bt
from jaxbt import errors

OBS = dict(x=jnp.float32(0.0), flag=jnp.bool_(False), many=jnp.zeros(3, bool))
COMMAND = dict(forward=jnp.int32(-2), turn=jnp.float32(0.0))
OK = bt.Condition("ok?", lambda o, b: o["flag"])
GO = bt.Action("go", lambda o, b: bt.act(bt.SUCCESS, forward=1))


def compile_(tree, **kw):
    return bt.compile(tree, obs=OBS, command=COMMAND, **kw)


def raises(cls, *fragments):
    """Expect `cls` with every fragment (the path, the culprit) in its message."""
    class Check:
        def __enter__(self):
            self.ctx = pytest.raises(cls)
            self.info = self.ctx.__enter__()
            return self.info

        def __exit__(self, *exc):
            out = self.ctx.__exit__(*exc)
            for fragment in fragments:
                assert fragment in str(self.info.value), (fragment, str(self.info.value))
            return out
    return Check()


@pytest.mark.parametrize("make", [
    lambda: bt.Sequence([]), lambda: bt.Fallback([]), lambda: bt.Parallel([]),
    lambda: bt.LearningControl("c", [], observation=[]),
    lambda: bt.LearningAction("a", [], observation=[])])
def test_empty_composite(make) -> None:
    with raises(errors.EmptyCompositeError, "at least one"):
        make()


def test_decorator_with_two_children() -> None:
    with raises(errors.DecoratorArityError, "Inverter", "exactly one child, got 2"):
        bt.Inverter([OK, GO])
    with raises(errors.DecoratorArityError, "exactly one child"):
        bt.Repeat([OK, GO], 2)
    with raises(errors.DecoratorArityError, "exactly one child"):
        bt.RunningIsFailure(OK, GO)  # the second node lands where the name goes


@pytest.mark.parametrize("m", [0, 3, -1])
def test_parallel_threshold_out_of_range(m: int) -> None:
    with raises(errors.ThresholdError, f"M={m}", "N=2"):
        bt.Parallel([OK, GO], threshold=m)


def test_non_node_child() -> None:
    with raises(errors.NotANodeError, "child 1", "str"):
        bt.Sequence([OK, "go"])
    with raises(errors.NotANodeError, "Guard", "Condition"):
        bt.Guard(GO, OK)
    with raises(errors.NotANodeError, "root"):
        compile_("not a tree")


def test_bad_counts() -> None:
    for make in (lambda: bt.Repeat(GO, 0), lambda: bt.Retry(GO, 1.5), lambda: bt.Timeout(GO, 0)):
        with pytest.raises(errors.NodeParameterError):
            make()


@pytest.mark.parametrize("fn, what", [
    (lambda o, b: o["x"], "float32[]"),
    (lambda o, b: o["many"], "bool[3]"),
    (lambda o, b: jnp.int32(1), "int32[]"),
])
def test_condition_returning_non_boolean_or_non_scalar(fn, what) -> None:
    tree = bt.Sequence([OK, bt.Fallback([GO, bt.Condition("bad", fn)])])
    with raises(errors.ConditionOutputError, "root/1:Fallback/1:bad", what):
        compile_(tree)


def test_action_writing_a_missing_or_mistyped_field() -> None:
    with raises(errors.CommandFieldError, "root/1:bad", "'jump'", "does not exist"):
        compile_(bt.Sequence([OK, bt.Action("bad", lambda o, b: bt.act(bt.SUCCESS, jump=True))]))
    with raises(errors.CommandFieldError, "root", "'forward'", "float32"):
        compile_(bt.Action("bad", lambda o, b: bt.act(bt.SUCCESS, forward=o["x"])))
    with raises(errors.CommandFieldError, "'turn'", "[3]"):
        compile_(bt.Action("bad", lambda o, b: bt.act(bt.SUCCESS, turn=jnp.zeros(3))))


def test_action_returning_something_else() -> None:
    with raises(errors.ActionOutputError, "root/0:bad", "ActionResult"):
        compile_(bt.Sequence([bt.Action("bad", lambda o, b: bt.SUCCESS)]))
    with raises(errors.ActionOutputError, "status", "float32"):
        compile_(bt.Action("bad", lambda o, b: bt.act(o["x"])))


def test_unknown_blackboard_entry() -> None:
    entries = [bt.Entry("known_one")]
    reads = bt.Sequence([OK, bt.Condition("reads", lambda o, b: b["nope"] > 0)])
    with raises(errors.UnknownEntryError, "root/1:reads", "'nope'"):
        compile_(reads, blackboard=entries)
    with raises(errors.UnknownEntryError, "root/0:know nope?", "'nope'"):
        compile_(bt.Sequence([bt.IsKnown("nope")]), blackboard=entries)
    with raises(errors.UnknownEntryError, "'nope'"):
        compile_(bt.Forget("nope"), blackboard=entries)
    with raises(errors.UnknownEntryError, "'nope'"):
        compile_(bt.Remember("nope", lambda o, b: o["x"]), blackboard=entries)
    with raises(errors.UnknownEntryError, "root", "'nope'"):
        compile_(bt.Action("w", lambda o, b: bt.act(bt.SUCCESS, bb={"nope": 1.0})),
                 blackboard=entries)


def test_blackboard_value_of_wrong_shape() -> None:
    entries = [bt.Entry("pos", (2,), jnp.float32)]
    with raises(errors.BlackboardValueError, "'pos'", "float32[2]"):
        compile_(bt.Remember("pos", lambda o, b: o["x"]), blackboard=entries)


def test_bad_entry_declarations() -> None:
    with pytest.raises(errors.BlackboardValueError, match="forget_after"):
        bt.Entry("e", forget_after=0)
    with pytest.raises(errors.BlackboardValueError, match="declared twice"):
        compile_(OK, blackboard=[bt.Entry("e"), bt.Entry("e")])
    with pytest.raises(errors.BlackboardValueError, match="does not fit"):
        bt.Entry("e", (2,), default=[1, 2, 3])


def test_duplicate_learning_node_names() -> None:
    a = bt.LearningAction("fight", [GO], observation=[OK])
    b = bt.LearningAction("fight", [GO], observation=[OK])
    with raises(errors.DuplicateNameError, "root/1:fight", "'fight'", "root/0:fight"):
        compile_(bt.Fallback([a, b]))


def test_leaf_function_failing_on_the_example_observation() -> None:
    with raises(errors.LeafFunctionError, "root/0:missing", "KeyError"):
        compile_(bt.Sequence([bt.Condition("missing", lambda o, b: o["no_such_key"])]))


def test_learning_node_misconfigurations() -> None:
    with raises(errors.LearningNodeError, "2 masks for 1 choices"):
        bt.LearningAction("a", [GO], observation=[OK], masks=[None, None])
    with raises(errors.LearningNodeError, "observation[0]"):
        bt.LearningAction("a", [GO], observation=["x"])
    with raises(errors.NotANodeError, "must be an Action"):
        bt.LearningAction("a", [OK], observation=[])
    bad_feature = bt.Feature("f", lambda o, b: o["x"], spaces.Box(0, 1, shape=(2,)))
    with raises(errors.LearningNodeError, "root/observation[0]:f", "Box[2]"):
        compile_(bt.LearningAction("a", [GO], observation=[bad_feature]))
    with raises(errors.LearningNodeError, "policies['nobody']"):
        compile_(bt.LearningAction("a", [GO], observation=[OK]), policies={"nobody": None})
    bad_mask = bt.Condition("m", lambda o, b: o["x"])
    with raises(errors.ConditionOutputError, "root/mask[0]:m"):
        compile_(bt.LearningAction("a", [GO], observation=[OK], masks=[bad_mask]))


def test_all_tree_errors_are_value_errors_with_a_path() -> None:
    with pytest.raises(errors.TreeError) as info:
        bt.Sequence([])
    assert isinstance(info.value, ValueError) and info.value.path == "Sequence('Sequence')"

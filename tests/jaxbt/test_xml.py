"""BehaviorTree.CPP v4 XML: round trips of random trees, the standard library's mapping,
includes and SubTree remapping, refusals naming file, line and ID, and hostile input."""

from __future__ import annotations

import dataclasses
import random

import jax.numpy as jnp
import pytest
from hypothesis import HealthCheck, assume, given, settings
from strategies import TreeBuilder, btcpp_specs, tree_specs

import jaxbt as bt
from jaxbt import xml

PERIOD = 100.0


def same_tree(a: bt.Node, b: bt.Node, path: str = "root") -> None:
    """Structural equality: same kinds and parameters; leaves and functions identical."""
    assert type(a) is type(b), f"{path}: {type(a).__name__} vs {type(b).__name__}"
    if not a.children:
        if isinstance(a, bt.Action) and a.fn in (xml.always_success, xml.always_failure):
            assert a.name == b.name and a.fn is b.fn, path
        elif isinstance(a, (bt.IsKnown, bt.Forget)):
            assert (a.name, a.entry) == (b.name, b.entry), path
        else:
            assert a is b, f"{path}: a different leaf object"
        return
    if isinstance(a, bt.LearningAction):
        assert a is b, path
        return
    for f in dataclasses.fields(a):
        if f.name in ("children", "child", "condition"):
            continue
        assert getattr(a, f.name) == getattr(b, f.name), f"{path}: {f.name}"
    assert len(a.children) == len(b.children), path
    for i, (x, y) in enumerate(zip(a.children, b.children, strict=True)):
        same_tree(x, y, f"{path}/{i}:{x.name}")


def round_trip(spec: tuple) -> None:
    try:
        tree = TreeBuilder().build(spec)
    except OverflowError:
        assume(False)
    text = xml.dump(tree, tick_period_ms=PERIOD)
    back = xml.load(text, leaves=xml.registry(tree), tick_period_ms=PERIOD)
    same_tree(tree, back)
    assert xml.dump(back, tick_period_ms=PERIOD) == text


@settings(deadline=None, max_examples=150, suppress_health_check=list(HealthCheck))
@given(spec=tree_specs(40))
def test_load_of_dump_is_the_same_tree_for_random_trees(spec: tuple) -> None:
    round_trip(spec)


@settings(deadline=None, max_examples=100, suppress_health_check=list(HealthCheck))
@given(spec=btcpp_specs(30))
def test_load_of_dump_is_the_same_tree_for_random_btcpp_trees(spec: tuple) -> None:
    round_trip(spec)


# ---------------------------------------------------------------- the standard library


def leaf_registry(seen: dict | None = None) -> dict:
    """Custom IDs A0..A3 (actions returning obs['status'][k]) and C (a condition)."""
    def action(k):
        def make(attrs):
            if seen is not None:
                seen.setdefault(attrs["name"], []).append(attrs)
            return bt.Action(attrs["name"], lambda o, b: bt.act(o["status"][k]))
        return make
    reg = {f"A{k}": action(k) for k in range(4)}
    reg["C"] = lambda attrs: bt.Condition(attrs["name"], lambda o, b: o["status"][0] == 1)
    return reg


def tree_of(body: str, **kw) -> bt.Node:
    text = f'<root BTCPP_format="4"><BehaviorTree ID="T">{body}</BehaviorTree></root>'
    return xml.load(text, leaves=leaf_registry(), **kw)


@pytest.mark.parametrize(("body", "kind", "fields"), [
    ("<Sequence><A0/></Sequence>", bt.Sequence, {"memory": True}),
    ("<ReactiveSequence><A0/></ReactiveSequence>", bt.Sequence, {"memory": False}),
    ("<Fallback><A0/></Fallback>", bt.Fallback, {"memory": True}),
    ("<ReactiveFallback><A0/></ReactiveFallback>", bt.Fallback, {"memory": False}),
    ("<SequenceWithMemory><A0/></SequenceWithMemory>", bt.SequenceWithMemory, {}),
    ("<Parallel success_count='1' failure_count='-1'><A0/><A1/></Parallel>",
     bt.ParallelMemory, {"success_threshold": 1, "failure_threshold": 2, "wait_all": False}),
    ("<Parallel><A0/><A1/></Parallel>", bt.ParallelMemory,
     {"success_threshold": 2, "failure_threshold": 1}),
    ("<ParallelAll max_failures='2'><A0/><A1/></ParallelAll>", bt.ParallelMemory,
     {"failure_threshold": 2, "wait_all": True}),
    ("<IfThenElse><C/><A0/><A1/></IfThenElse>", bt.IfThenElse, {"memory": True}),
    ("<WhileDoElse><C/><A0/></WhileDoElse>", bt.IfThenElse, {"memory": False}),
    ("<Inverter><A0/></Inverter>", bt.Inverter, {}),
    ("<ForceSuccess><A0/></ForceSuccess>", bt.ForceSuccess, {}),
    ("<ForceFailure><A0/></ForceFailure>", bt.ForceFailure, {}),
    ("<KeepRunningUntilFailure><A0/></KeepRunningUntilFailure>", bt.SuccessIsRunning, {}),
    ("<Repeat num_cycles='3'><A0/></Repeat>", bt.Repeat, {"n": 3}),
    ("<Repeat num_cycles='-1'><A0/></Repeat>", bt.SuccessIsRunning, {}),
    ("<RetryUntilSuccessful num_attempts='2'><A0/></RetryUntilSuccessful>", bt.Retry, {"n": 2}),
    ("<RetryUntilSuccessful num_attempts='-1'><A0/></RetryUntilSuccessful>",
     bt.FailureIsRunning, {}),
    ("<RunOnce then_skip='false'><A0/></RunOnce>", bt.RunOnce, {}),
    ("<Timeout msec='250'><A0/></Timeout>", bt.TimeLimit, {"ticks": 3}),
    ("<AlwaysSuccess/>", bt.Action, {"fn": xml.always_success}),
    ("<AlwaysFailure name='no'/>", bt.Action, {"fn": xml.always_failure, "name": "no"}),
    ("<UnsetBlackboard key='goal'/>", bt.Forget, {"entry": "goal"}),
    ("<Action ID='A2' name='explicit'/>", bt.Action, {"name": "explicit"}),
])
def test_standard_nodes_map_onto_jaxbt(body: str, kind: type, fields: dict) -> None:
    node = tree_of(body, tick_period_ms=PERIOD)
    assert type(node) is kind
    for field, value in fields.items():
        assert getattr(node, field) == value, field


def ticks_of(node: bt.Node, schedule: list[list[int]]) -> list[int]:
    tree = bt.compile(node, obs={"status": jnp.ones(4, jnp.int32)})
    state, out = tree.init(), []
    for row in schedule:
        res = tree.tick(None, state, {"status": jnp.asarray(row + [1] * (4 - len(row)))})
        state = res.state
        out.append(int(res.status))
    return out


def test_delay_and_sleep_count_milliseconds_as_ticks() -> None:
    S, R = int(bt.SUCCESS), int(bt.RUNNING)
    delay = tree_of("<Delay delay_msec='200'><A0/></Delay>", tick_period_ms=PERIOD)
    assert ticks_of(delay, [[S]] * 4) == [R, R, S, R]     # A0 first ticked at tick 2
    assert ticks_of(delay, [[R]] * 4) == [R, R, R, R]
    sleep = tree_of("<Sleep msec='150'/>", tick_period_ms=PERIOD)
    assert ticks_of(sleep, [[S]] * 3) == [R, R, S]
    timeout = tree_of("<Timeout msec='200'><A0/></Timeout>", tick_period_ms=PERIOD)
    assert ticks_of(timeout, [[R]] * 3) == [R, R, int(bt.FAILURE)]


MAIN = """<?xml version="1.0"?>
<root BTCPP_format="4" main_tree_to_execute="Main">
  <include path="sub/lib.xml"/>
  <BehaviorTree ID="Main">
    <Sequence>
      <SubTree ID="Go" target="{goal}"/>
      <SubTree ID="Go" _autoremap="true"/>
      <SubTree ID="Go"/>
      <SubTree ID="Go" target="kitchen" speed="{fast}"/>
      <Mover/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Unused"><AlwaysFailure/></BehaviorTree>
  <TreeNodesModel>
    <Action ID="Mover"><input_port name="target" default="{home}"/>
      <input_port name="speed" default="1.5"/></Action>
  </TreeNodesModel>
</root>
"""
LIB = """<root BTCPP_format="4">
  <BehaviorTree ID="Go"><Mover target="{target}" speed="{speed}"/></BehaviorTree>
</root>
"""


def test_files_includes_main_tree_and_subtree_port_remapping(tmp_path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "lib.xml").write_text(LIB)
    (tmp_path / "main.xml").write_text(MAIN)
    seen: list[dict] = []

    def mover(attrs):
        seen.append(dict(attrs))
        return bt.Action(attrs["name"], lambda o, b: bt.act(bt.SUCCESS))

    tree = xml.load(tmp_path / "main.xml", leaves={"Mover": mover})
    assert [c.kind for c in tree.children] == ["SubTree"] * 4 + ["Action"]
    assert [c.name for c in tree.children[:4]] == ["Go"] * 4
    assert [(s["target"], s["speed"]) for s in seen] == [
        ("{goal}", "{Go/speed}"),      # remapped; speed private to this instance
        ("{target}", "{speed}"),       # _autoremap: the parent's entries of the same name
        ("{Go[3]/target}", "{Go[3]/speed}"),  # no remapping: private entries
        ("kitchen", "{fast}"),         # a literal port value
        ("{home}", "1.5"),             # TreeNodesModel defaults
    ]
    assert xml.key(seen[0]["target"]) == "goal"
    ticks_of(tree, [[1]])  # compiles and ticks


@pytest.mark.parametrize(("body", "needle"), [
    ('<Script code="x:=1"/>', "Script expressions are not supported"),
    ('<A0 _skipIf="x &gt; 1"/>', "script attributes"),
    ("<Nope/>", "unknown node ID 'Nope'"),
    ("<RunOnce><A0/></RunOnce>", "then_skip"),
    ("<Timeout msec='100'><A0/></Timeout>", "tick_period_ms"),
    ("<Repeat num_cycles='{n}'><A0/></Repeat>", "must be an integer"),
    ("<Inverter><A0/><A1/></Inverter>", "exactly one child"),
    ("<Sequence colour='red'><A0/></Sequence>", "unknown ports ['colour']"),
    ("<Parallel success_count='3'><A0/><A1/></Parallel>", "success_count=3"),
    ("<Switch2 variable='{v}'><A0/></Switch2>", "Switch"),
])
def test_unsupported_input_is_refused_naming_file_line_and_id(body: str, needle: str) -> None:
    text = f'<root BTCPP_format="4">\n<BehaviorTree ID="T">\n{body}\n</BehaviorTree>\n</root>'
    with pytest.raises(xml.XMLError) as err:
        xml.load(text, leaves=leaf_registry())
    assert needle in str(err.value)
    assert err.value.file == "<text>" and err.value.line == 3
    assert str(err.value).startswith("<text>:3 <")


def test_refusals_in_files_name_the_file(tmp_path) -> None:
    path = tmp_path / "bad.xml"
    path.write_text('<root BTCPP_format="4"><BehaviorTree ID="T">\n\n<Script code="1"/>'
                    "</BehaviorTree></root>")
    with pytest.raises(xml.XMLError, match=r"bad\.xml:3 <Script>"):
        xml.load(path)


# ---------------------------------------------------------------- hostile input

BOMB = """<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;">]>
<root BTCPP_format="4"><BehaviorTree ID="T"><AlwaysSuccess name="&lol2;"/></BehaviorTree></root>
"""
EXTERNAL = """<?xml version="1.0"?>
<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>
<root BTCPP_format="4"><BehaviorTree ID="T"><AlwaysSuccess name="&x;"/></BehaviorTree></root>
"""
NETWORK = """<?xml version="1.0"?>
<!DOCTYPE root SYSTEM "http://example.invalid/bt.dtd">
<root BTCPP_format="4"><BehaviorTree ID="T"><AlwaysSuccess/></BehaviorTree></root>
"""


@pytest.mark.parametrize("text", [BOMB, EXTERNAL, NETWORK], ids=["bomb", "external", "dtd"])
def test_entities_and_dtds_are_refused(text: str) -> None:
    with pytest.raises(xml.XMLError, match="DOCTYPE"):
        xml.load(text)


def test_depth_and_size_are_bounded() -> None:
    deep = "<Inverter>" * (xml.MAX_DEPTH + 1) + "<AlwaysSuccess/>" + "</Inverter>" * (
        xml.MAX_DEPTH + 1)
    with pytest.raises(xml.XMLError, match="nested deeper"):
        xml.load(f'<root BTCPP_format="4"><BehaviorTree ID="T">{deep}</BehaviorTree></root>')
    with pytest.raises(xml.XMLError, match="larger than"):
        xml.load(b"<root>" + b" " * (xml.MAX_BYTES + 1) + b"</root>")


def sample_file() -> tuple[str, dict]:
    b = TreeBuilder()
    tree = bt.Sequence([
        bt.SubTree("s", bt.Fallback([b.condition(), b.action()], memory=True)),
        bt.Parallel([b.action(), bt.Inverter(b.condition())], threshold=1),
        bt.Repeat(b.action(), 2), bt.IsKnown("e_flag")])
    return xml.dump(tree), xml.registry(tree)


def test_truncated_malformed_and_random_files_raise_one_clear_error() -> None:
    text, leaves = sample_file()
    data = text.encode()
    rng = random.Random(0)
    cases = [data[:k] for k in range(0, len(data), 7)]
    for _ in range(300):
        mutated = bytearray(data)
        for _ in range(rng.randint(1, 4)):
            op, at = rng.randrange(3), rng.randrange(len(mutated))
            if op == 0:
                mutated[at] = rng.randrange(256)
            elif op == 1:
                del mutated[at:at + rng.randint(1, 20)]
            else:
                mutated[at:at] = rng.choice([b"<", b">", b"/", b'"', b"{", b"&", b"\x00"])
        cases.append(bytes(mutated))
    cases += [bytes(rng.randrange(256) for _ in range(rng.randint(0, 400))) for _ in range(100)]
    loaded = 0
    for case in cases:
        try:
            xml.load(case, leaves=leaves)
            loaded += 1
        except xml.XMLError as e:
            assert str(e) and e.file == "<text>"
    assert loaded < len(cases) // 2  # most mutations are caught, none escapes as another error


def test_a_loaded_tree_is_written_back_under_its_own_ids() -> None:
    text = ('<root BTCPP_format="4" main_tree_to_execute="MainTree">\n'
            '  <BehaviorTree ID="MainTree">\n'
            '    <Sequence name="Sequence">\n'
            '      <A0 name="A0"/>\n'
            '      <Action ID="C" name="check"/>\n'
            '    </Sequence>\n  </BehaviorTree>\n')
    tree = xml.load(text + "</root>", leaves=leaf_registry())
    out = xml.dump(tree)
    compact = text.replace('<Action ID="C" name="check"/>', '<C name="check"/>')
    assert out.startswith('<?xml version="1.0" encoding="UTF-8"?>\n' + compact)
    assert '<Condition ID="C"/>' in out and '<Action ID="A0"/>' in out

"""Text and Graphviz rendering: structure, symbols and status colours checked against the tree
and against statuses computed by hand or by the compiled tick."""

from __future__ import annotations

import re
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbt
from jaxbt import display, examples
from jaxbt.status import FAILURE, INVALID, RUNNING, SUCCESS
from sims import commands
from train.thesis.exp1 import figure13
from train.thesis.leaves import (
    IN_RANGE,
    SAFE_DISTANCE,
    fight_actions,
    fight_conditions,
    figure13_obs,
    random_figure13_obs,
)

BATCH = 64


@pytest.fixture(scope="module")
def fight():
    """Figure 13 compiled, with one jitted vmapped tick over a random batch."""
    bt = jaxbt.compile(figure13(), obs=figure13_obs(),
                       command=commands.noop())
    tick = jax.jit(jax.vmap(bt.tick, in_axes=(None, 0, 0, 0)))
    obs = random_figure13_obs(jax.random.key(0), BATCH)
    states = jax.vmap(bt.init)(jax.random.split(jax.random.key(1), BATCH))
    out = tick({}, states, obs, jax.random.split(jax.random.key(2), BATCH))
    return bt, obs, out


def one_world(close: bool, distance: float, targeted: bool) -> dict:
    return {"enemy_close": jnp.asarray(close), "enemy_distance": jnp.asarray(distance, jnp.float32),
            "enemy_targeted": jnp.asarray(targeted)}


def test_text_has_one_line_per_node_indented_by_depth():
    tree = figure13()
    rows = display.rows(tree)
    lines = display.text(tree).split("\n")
    assert len(lines) == len(rows) == len(jaxbt.iter_nodes(tree))
    for row, line in zip(rows, lines, strict=True):
        prefix = re.match(r"^[│├└─ ]*", line).group(0)
        assert len(prefix) == 4 * row.depth, line
        assert line[len(prefix):] == display.label(row.node)


def test_labels_use_the_thesis_symbols():
    c = fight_conditions()
    a = fight_actions()
    assert display.label(jaxbt.Sequence([a["stop move"]])) == "→"
    assert display.label(jaxbt.Sequence([a["stop move"]], name="fight")) == "→ fight"
    assert display.label(jaxbt.Fallback([a["stop move"]], memory=True)) == "?ᴹ"
    assert display.label(jaxbt.Sequence([a["stop move"]], memory=True), "ascii") == "->M"
    par = jaxbt.Parallel([a["move left"], a["start attack"], a["stop move"]], threshold=2)
    assert display.label(par) == "≡2/3"
    assert display.label(jaxbt.Inverter(c["enemy close?"])) == "◇ Inverter"
    assert display.label(jaxbt.Repeat(a["stop move"], n=3)) == "◇ Repeat(3)"
    assert display.label(jaxbt.Timeout(a["stop move"], ticks=5)) == "◇ Timeout(5 ticks)"
    assert display.label(c["enemy close?"]) == "(enemy close?)"
    assert display.label(a["move left"]) == "move left"
    assert display.label(jaxbt.SubTree("Move with jump", a["move left"])) == "{Move with jump}"
    fight = jaxbt.LearningAction("Fight", actions=(a["move left"], a["stop move"]))
    assert display.label(fight) == "*Fight"


def test_ascii_text_is_ascii():
    tree = jaxbt.Sequence([jaxbt.Inverter(fight_conditions()["enemy close?"]),
                           jaxbt.Parallel([fight_actions()["move left"]])])
    assert display.text(tree, charset="ascii").isascii()
    with pytest.raises(ValueError, match="charset"):
        display.text(tree, charset="latin")


def test_status_marks_match_a_hand_ticked_world(fight):
    bt, _, _ = fight
    # close, out of range: approach. Root RUNNING, move forward RUNNING, the rest not ticked.
    out = jax.jit(bt.tick)({}, bt.init(jax.random.key(0)), one_world(True, 5.0, False),
                           jax.random.key(1))
    expected = {0: RUNNING, 1: SUCCESS, 2: RUNNING, 3: FAILURE, 4: RUNNING}
    marks = {SUCCESS: "✓", FAILURE: "✗", RUNNING: "…", INVALID: "·"}
    lines = display.text(bt, out.trace).split("\n")
    for i, line in enumerate(lines):
        assert line.endswith("  " + marks[expected.get(i, INVALID)]), line


def test_statuses_picks_the_world_of_a_batched_trace(fight):
    bt, obs, out = fight
    for w in (0, 7, BATCH - 1):
        single = jax.jit(bt.tick)({}, bt.init(jax.random.key(0)),
                                  jax.tree.map(lambda x, w=w: x[w], obs), jax.random.key(1))
        np.testing.assert_array_equal(display.statuses(bt, out.trace, w),
                                      np.asarray(single.trace.status))
    with pytest.raises(display.TraceShapeError, match="14 nodes"):
        display.statuses(bt, np.zeros((BATCH, 3), np.int8))


def test_summary_fractions_match_the_observations(fight):
    bt, obs, out = fight
    rows = {r["path"]: r for r in display.summary_rows(bt, out.trace)}
    close = np.asarray(obs["enemy_close"])
    dist = np.asarray(obs["enemy_distance"])
    assert rows["root"]["ticked"] == 1.0
    assert rows["root/0:enemy close?"]["success"] == pytest.approx(close.mean())
    assert rows["root/1:Fallback"]["ticked"] == pytest.approx(close.mean())
    reached_attack = close & (dist < IN_RANGE) & (dist > SAFE_DISTANCE)
    assert rows["root/6:start attack"]["ticked"] == pytest.approx(reached_attack.mean())
    assert rows["root"]["success"] == pytest.approx(reached_attack.sum() / BATCH)
    table = display.summary(bt, out.trace)
    assert len(table.split("\n")) == 2 + len(bt.nodes)


def test_dot_has_every_node_and_edge_coloured_by_status(fight):
    pydot = pytest.importorskip("pydot")
    bt, _, out = fight
    world = 3
    status = np.asarray(out.trace.status[world])
    (graph,) = pydot.graph_from_dot_data(display.dot(bt, out.trace, world))
    nodes = {n.get_name(): n for n in graph.get_nodes() if re.fullmatch(r"n\d+", n.get_name())}
    assert len(nodes) == len(bt.nodes)
    edges = {(e.get_source(), e.get_destination()) for e in graph.get_edges()}
    assert edges == {(f"n{i.parent}", f"n{i.index}") for i in bt.nodes if i.parent >= 0}
    colours = {SUCCESS: "#8fd18f", FAILURE: "#f28b82", RUNNING: "#ffe066", INVALID: "#d9d9d9"}
    for info in bt.nodes:
        node = nodes[f"n{info.index}"]
        assert node.get("fillcolor").strip('"') == colours[int(status[info.index])]
        shape = node.get("shape").strip('"')
        if isinstance(info.node, jaxbt.Condition):
            assert shape == "ellipse"
        else:
            assert shape == "box"


def test_dot_without_trace_is_unfilled():
    source = display.dot(examples.bottle_back_chained())
    assert "fillcolor" not in source
    assert source.count("->") == len(display.rows(examples.bottle_back_chained())) - 1


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz 'dot' is not installed")
def test_render_png_and_svg(fight):
    bt, _, out = fight
    png = display.render(bt, out.trace, 0, "png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    svg = display.render(bt, fmt="svg").decode()
    assert "<svg" in svg and "enemy close?" in svg
    assert display.show(bt, out.trace, 0)._repr_png_() == png


def test_render_without_dot_draws_with_matplotlib(monkeypatch):
    """With `dot` hidden, render draws the tree itself: one box per node, filled by status."""
    monkeypatch.setattr(display.shutil, "which", lambda name: None)
    tree = examples.bottle_back_chained()
    bt = jaxbt.compile(tree, obs=examples.bottle_obs(),
                       command=examples.symbolic_command(examples.BOTTLE_EFFECTS))
    obs = examples.random_bottle_obs(jax.random.key(0), 16)
    out = jax.vmap(lambda o: bt.tick(None, bt.init(), o))(obs)
    png = display.render(bt, out.trace, 0)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    svg = display.render(bt, out.trace, 0, fmt="svg", title="fight").decode()
    assert "<svg" in svg
    codes = display.statuses(bt, out.trace, 0)
    for code in set(codes.tolist()):
        assert display._FILL[code] in svg, f"no box coloured for status {code}"
    plain = display.render(bt, fmt="svg").decode()
    assert display._FILL[1] not in plain and "#ffffff" in plain
    assert display.show(bt, out.trace, 0)._repr_png_()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="fmt"):
        display.render(tree, fmt="gif")


def test_drawing_layout_centres_parents_over_their_children():
    from jaxbt import draw

    tree = examples.bottle_back_chained()
    pos = draw.positions(tree)
    all_rows = display.rows(tree)
    leaves = [p for r, p in zip(all_rows, pos, strict=True) if not r.node.children]
    assert [x for x, _ in leaves] == list(range(len(leaves)))
    for r, (x, d) in zip(all_rows, pos, strict=True):
        kids = [pos[c.index] for c in all_rows if c.parent == r.index]
        if kids:
            assert x == (kids[0][0] + kids[-1][0]) / 2 and all(k[1] == d + 1 for k in kids)

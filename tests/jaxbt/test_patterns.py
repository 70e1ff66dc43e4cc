"""Design-pattern builders: the shapes they build, PPA back-chained trees reaching their goal in
a symbolic world (bottle example and random problems), and the documented errors."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxbt
from jaxbt import display, examples, patterns
from jaxbt.patterns import ActionTemplate, PlanCycleError, UnreachableGoalError, back_chain


def world_step(facts: dict[str, bool], command: dict, effects: dict) -> dict[str, bool]:
    """The symbolic world, written plainly: a commanded action whose preconditions all hold
    makes its postconditions true."""
    out = dict(facts)
    for name, (pre, post) in effects.items():
        if bool(command[name]) and all(facts[p] for p in pre):
            for p in post:
                out[p] = True
    return out


def run_until_goal(tree: jaxbt.Node, effects: dict, goal: str, facts: dict, max_ticks: int):
    """Tick the compiled tree (eagerly, one world) in the symbolic world; returns the number of
    ticks until the goal fact holds (None if it never does) and the actions ticked."""
    obs = {f: np.bool_(v) for f, v in facts.items()}
    bt = jaxbt.compile(tree, obs=obs, command=examples.symbolic_command(effects))
    state = bt.init(jax.random.key(0))
    for t in range(max_ticks + 1):
        if facts[goal]:
            return t
        out = bt.tick({}, state, {f: np.bool_(v) for f, v in facts.items()}, jax.random.key(t))
        state = out.state
        facts = world_step(facts, out.command, effects)
    return None


def test_explicit_success_puts_the_goal_first():
    c, a = examples.bottle_conditions()[0], examples.bottle_actions()
    one = patterns.explicit_success(c, a[0])
    assert isinstance(one, jaxbt.Fallback) and one.children == (c, a[0])
    many = patterns.explicit_success(c, [a[0], a[1]])
    assert many.children[0] is c and isinstance(many.children[1], jaxbt.Sequence)
    assert many.children[1].children == (a[0], a[1])
    with pytest.raises(jaxbt.TreeError, match="Condition"):
        patterns.explicit_success(a[0], a[1])


def test_implicit_sequence_is_figure_8():
    grab, remove, fill = examples.bottle_actions()
    grabbed, removed, filled = examples.bottle_conditions()
    tree = patterns.implicit_sequence([(grab, grabbed), (remove, removed), (fill, filled)])
    assert isinstance(tree, jaxbt.Fallback)
    first, second, third, last = tree.children
    assert first is filled and last is grab
    assert second.children == (removed, fill) and third.children == (grabbed, remove)
    with pytest.raises(jaxbt.TreeError, match="steps"):
        patterns.implicit_sequence([])


def test_back_chained_bottle_is_figure_9():
    text = display.text(examples.bottle_back_chained())
    assert text == "\n".join([
        "?",
        "├── (bottle filled?)",
        "└── →",
        "    ├── ?",
        "    │   ├── (cap removed?)",
        "    │   └── →",
        "    │       ├── ?",
        "    │       │   ├── (bottle grabbed?)",
        "    │       │   └── grab bottle",
        "    │       └── remove cap",
        "    └── fill with water",
    ])


@pytest.mark.parametrize("stage", [0, 1, 2, 3])
def test_back_chained_bottle_reaches_the_goal_from_any_stage(stage):
    facts = {f: i < stage for i, f in enumerate(examples.BOTTLE_FACTS)}
    ticks = run_until_goal(examples.bottle_back_chained(), examples.BOTTLE_EFFECTS,
                           "bottle_filled", facts, max_ticks=3)
    assert ticks == 3 - stage  # one tick per missing step, no wasted tick


def random_problem(rng: np.random.Generator, n_facts: int) -> dict:
    """A random acyclic PPA problem: fact i is achieved by one or two actions whose
    preconditions are earlier facts; the goal is the last fact."""
    effects = {}
    for i in range(n_facts):
        for k in range(int(rng.integers(1, 3))):
            n_pre = int(rng.integers(0, min(i, 3) + 1))
            pre = tuple(f"f{j}" for j in sorted(rng.choice(i, size=n_pre, replace=False))) \
                if n_pre else ()
            effects[f"a{i}_{k}"] = (pre, (f"f{i}",))
    return effects


@pytest.mark.parametrize("seed", range(5))
def test_back_chained_random_problem_reaches_the_goal(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 6))
    effects = random_problem(rng, n)
    goal = f"f{n - 1}"
    tree = back_chain(examples.fact(goal), examples.symbolic_templates(effects))
    facts = {f"f{i}": bool(rng.random() < 0.3) for i in range(n)}
    facts[goal] = False
    # every tick achieves at least one missing fact, so n ticks always suffice
    ticks = run_until_goal(tree, effects, goal, facts, max_ticks=n)
    assert ticks is not None and ticks <= n - sum(facts.values())


def test_back_chain_refuses_an_unreachable_goal():
    templates = examples.symbolic_templates({"remove_cap": (("bottle_grabbed",), ("cap_removed",))})
    with pytest.raises(UnreachableGoalError, match="no action achieves 'bottle filled\\?'"):
        back_chain(examples.fact("bottle_filled"), templates)
    with pytest.raises(UnreachableGoalError) as err:
        back_chain(examples.fact("cap_removed"), templates)
    assert err.value.path == "back_chain(cap removed? -> remove cap -> bottle grabbed?)"
    tree = back_chain(examples.fact("cap_removed"), templates, given=["bottle grabbed?"])
    assert display.leaf_names(tree) == ["cap removed?", "bottle grabbed?", "remove cap"]


def test_back_chain_refuses_a_cycle():
    effects = {"a": (("y",), ("x",)), "b": (("x",), ("y",))}
    with pytest.raises(PlanCycleError, match="'x\\?' requires itself") as err:
        back_chain(examples.fact("x"), examples.symbolic_templates(effects))
    assert err.value.path == "back_chain(x? -> a -> y? -> b -> x?)"


def test_action_template_checks_its_fields():
    a = examples.bottle_actions()[0]
    with pytest.raises(jaxbt.TreeError, match="postcondition"):
        ActionTemplate(a)
    with pytest.raises(TypeError, match="postconditions\\[0\\]"):
        ActionTemplate(a, postconditions=(a,))
    with pytest.raises(TypeError, match="Node"):
        ActionTemplate("grab", postconditions=(examples.fact("x"),))
    single = ActionTemplate(a, examples.fact("x"), examples.fact("y"))
    assert single.preconditions[0].name == "x?" and len(single.postconditions) == 1


def test_several_goals_make_a_sequence():
    templates = examples.symbolic_templates(examples.BOTTLE_EFFECTS)
    tree = back_chain([examples.fact("bottle_grabbed"), examples.fact("cap_removed")], templates)
    assert isinstance(tree, jaxbt.Sequence) and len(tree.children) == 2

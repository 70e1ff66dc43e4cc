"""Appendix A (Figure 45, Table 9) and the thesis's open question 6: *GatherOrBuild, a learning
control node whose children are Experiment 4's Gather and Build sub-trees, which themselves run
on the learning nodes *Movement and *Targeting, all trained in one tree.

    rows = run_experiment("results/appendix_a", budget="quick", seeds=3)

Three regimes, on the same budget of world ticks and the same seeds:
- "together_tick": every node from scratch at once, *GatherOrBuild re-choosing every tick with a
  transition per tick (the thesis's setting, which it found unstable);
- "staged": *Movement and *Targeting pre-trained in Experiment 4's tree for half the ticks,
  then frozen while *GatherOrBuild trains for the other half (the thesis's workaround);
- "together_option": every node from scratch at once, *GatherOrBuild running each choice as an
  option (`LearningControl(memory=True)`: call and return) and learning from one semi-MDP
  transition per option (`NodeLearner(credit="option")`), the options framework of Sutton,
  Precup and Singh that the thesis names as the way forward.

The children report progress as SUCCESS: Gather on the tick a log enters the inventory, Build on
the tick a blueprint block is placed (the watcher beside the plan keeps last tick's counts on the
blackboard), so Table 9's "episode ends on SUCCESS" is one unit of progress; each child fails
after `OPTION_TICKS` ticks without it (`Timeout`), so no option runs for ever.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium.spaces as spaces
import jax
import jax.numpy as jnp
import numpy as np

from jaxbt import (
    RUNNING,
    Action,
    CompiledTree,
    Condition,
    Entry,
    Fallback,
    Feature,
    LearningControl,
    Node,
    Parallel,
    SuccessIsRunning,
    Timeout,
    act,
)
from jaxbt import Sequence as SequenceNode
from sims.constants import Item
from train.nodes.learners import NodeLearner
from train.nodes.rewards import NodeTrace, Obs, ends_on_success
from train.nodes.trainer import TreeLearningSetup, TreeTrainer, train_tree
from train.thesis import exp4
from train.thesis.budgets import Budget, ExperimentError, budget_of, replace_budget
from train.thesis.conclusions import conclusions_markdown, judge
from train.thesis.exp1 import evaluation_params
from train.thesis.house_leaves import (
    AIM,
    GOAL,
    gather_goal,
    house_actions,
    house_conditions,
)
from train.thesis.house_leaves import blackboard as house_blackboard
from train.thesis.house_worlds import training_worlds, worlds
from train.thesis.rewards import MovementReward, status_reward
from train.thesis.stats import row_statistics

PARENT = "GatherOrBuild"
GATHER, BUILD = 0, 1
"""*GatherOrBuild's children, in order (its actions)."""

REGIMES = ("together_tick", "staged", "together_option")
HOUSE = "walls"
"""Appendix A builds the walls-only house: Experiment 4's learned sub-trees finish it."""

OPTION_TICKS = 400
"""A child that makes no progress for this many consecutive ticks fails (`Timeout`)."""

PARENT_WIDTHS = (32, 16)
PARENT_SCALE = 0.01
"""Table 9's +100 / -10 / -0.5 learned at this scale (Q-values of order 1)."""

LAST_LOGS, LAST_LEFT = "last logs", "last blocks left"
COUNT_SCALE = 10.0
"""The parent's observation (planks, logs, blocks left) is divided by this."""

SEEDS = 3
MISSIONS = 25
EVAL_SEED = 10_000
"""Every regime and seed is evaluated on the missions of this key (runs of other seeds made
apart too: `merge_results`)."""


# ---------------------------------------------------------------- the tree


def blackboard() -> tuple[Entry, ...]:
    """Experiment 4's entries plus last tick's log count and blocks left (the watcher's)."""
    return house_blackboard() + (Entry(LAST_LOGS, (), jnp.int32, 0),
                                 Entry(LAST_LEFT, (), jnp.int32, 0))


def _gained_log(obs, bb) -> jax.Array:
    return bb.known(LAST_LOGS) & (obs["inventory"][Item.LOG] > bb[LAST_LOGS])


def _placed_block(obs, bb) -> jax.Array:
    return bb.known(LAST_LEFT) & (obs["blocks_left"] < bb[LAST_LEFT])


def watcher() -> Action:
    """Writes this tick's log count and blocks left for the next tick's progress checks; it
    runs last beside the plan and returns RUNNING, so it never ends the Parallel."""
    return Action("watch progress", lambda obs, bb: act(RUNNING, bb={
        LAST_LOGS: obs["inventory"][Item.LOG], LAST_LEFT: obs["blocks_left"]}))


def gather_child() -> Node:
    """{Gather: log}: Figure 39, succeeding on the tick a log was gained."""
    c, a = house_conditions(), house_actions()
    gained = Condition("log gained?", _gained_log)
    # Figure 39's SUCCESS (a log found and remembered) is a step on the way, not progress
    steps = SuccessIsRunning(exp4.gather(c, a), name="on the way")
    return Timeout(Fallback([gained, steps], name="Gather: log"), OPTION_TICKS,
                   name="Gather (timed)")


def build_child() -> Node:
    """{Build without gathering} (Figure 46): the door, then Figure 38's Build without its
    Gather branch, succeeding on the tick a block was placed; FAILURE when the next block can
    be neither placed nor crafted from what is held."""
    c, a = house_conditions(), house_actions()
    has_log = Condition("has a log?", lambda obs, bb: obs["inventory"][Item.LOG] >= 1)
    door = Fallback([c["door crafted?"], SequenceNode([c["has 6 planks?"], a["craft door"]]),
                     SequenceNode([has_log, a["craft planks"]])], name="Door")
    blocks = Fallback([SequenceNode([c["has b?"], exp4.place(c, a, learned=True)]),
                       SequenceNode([c["has source of b?"], a["craft b"]])], name="Build: b")
    placed = Condition("block placed?", _placed_block)
    body = Fallback([placed, c["block at p is b?"], SequenceNode([door, blocks])],
                    name="Build without gathering")
    return Timeout(body, OPTION_TICKS, name="Build (timed)")


def parent_observation() -> tuple[Feature, ...]:
    """Table 9's node observes the planks and logs held and the blocks left to place."""
    def count(name, fn):
        return Feature(name, lambda obs, bb: (jnp.asarray(fn(obs), jnp.float32)
                                              / COUNT_SCALE).reshape((1,)),
                       spaces.Box(0.0, np.inf, shape=(1,)))
    return (count("planks", lambda o: o["inventory"][Item.PLANKS]),
            count("logs", lambda o: o["inventory"][Item.LOG]),
            count("blocks left", lambda o: o["blocks_left"]))


def gather_or_build(memory: bool) -> LearningControl:
    """*GatherOrBuild over the two children; `memory` runs each choice as an option."""
    return LearningControl(PARENT, [gather_child(), build_child()], parent_observation(),
                           memory=memory)


def nested_tree(memory: bool = True) -> Node:
    """Figure 45 beside Experiment 4's learned motor layer and the progress watcher."""
    plan = Fallback([Condition("house built?", lambda obs, bb: obs["house_built"]),
                     gather_or_build(memory)], name="house plan")
    return Parallel([plan, exp4.on_marker(GOAL, exp4.movement_node(), "move"),
                     exp4.on_marker(AIM, exp4.targeting_node(), "aim"), watcher()],
                    threshold=1, name="Nested house")


def compile_nested(env: Any, memory: bool, policies: Mapping[str, Any] | None = None
                   ) -> CompiledTree:
    return exp4.compile_house(nested_tree(memory), env, policies, blackboard=blackboard(),
                              name="nested house")


# ---------------------------------------------------------------- rewards


def chosen_goal(obs: Obs, node: NodeTrace) -> jax.Array:
    """The goal of the child *GatherOrBuild chose this tick, read from the tick's trace: the
    log while gathering, the stand point while building."""
    gathering = node.trace.learning[PARENT].action == GATHER
    return jnp.where(gathering, gather_goal(obs), obs["target_stand"])


movement_reward = MovementReward(goal=chosen_goal)
"""Table 7's *Movement row toward the chosen child's goal."""


def built_reward(obs: Obs, next_obs: Obs, node: NodeTrace) -> jax.Array:
    """The mission's metric: 1 on the tick the house is built (a mission's return is whether
    it was finished)."""
    del obs, node
    return jnp.asarray(next_obs["house_built"], jnp.float32)


# ---------------------------------------------------------------- learning


PARENT_LEARNING_STARTS = 1000
"""Stable-Baselines' DQN default (the thesis trained this node with its DQN). The house
DQN's own (a tenth of the run, at most 10,000) can exceed the parent's transitions over a
whole run with option credit (one per option), and then the parent never makes a gradient
step."""


def parent_learner(budget: Budget, credit: str) -> NodeLearner:
    """Table 9's node: DQN with an MLP 32-16, status rewards, the episode ending on SUCCESS,
    learning from its `PARENT_LEARNING_STARTS`-th transition on."""
    algo = exp4.house_dqn(budget)
    algo = algo.replace(widths=PARENT_WIDTHS,
                        learning_starts=min(algo.learning_starts, PARENT_LEARNING_STARTS))
    return NodeLearner(algo, reward=status_reward, terminal=ends_on_success,
                       reward_scale=PARENT_SCALE, credit=credit)


def pretrain_setup(budget: Budget, env: Any = None) -> TreeLearningSetup:
    """The staged regime's first half: Experiment 4's learned tree on the Appendix A house."""
    setup = exp4.learning_setup(budget, env or training_worlds(HOUSE))
    return dataclasses.replace(setup, mission_reward=built_reward)


def regime_setup(regime: str, budget: str | Budget, pretrained: Mapping[str, Any] | None = None,
                 env: Any = None) -> TreeLearningSetup:
    """The nested tree and its learners for a regime; "staged" freezes *Movement and
    *Targeting at `pretrained` (their trained parameters)."""
    if regime not in REGIMES:
        raise ExperimentError(f"unknown regime {regime!r}; known: {REGIMES}")
    if regime == "staged" and pretrained is None:
        raise ExperimentError("the staged regime needs the pre-trained *Movement and *Targeting")
    budget = budget_of(budget)
    algo = exp4.house_dqn(budget)
    frozen = regime == "staged"
    init = pretrained or {}
    learners = {
        PARENT: parent_learner(budget, "option" if regime == "together_option" else "tick"),
        exp4.MOVEMENT: NodeLearner(algo, reward=movement_reward,
                                   reward_scale=exp4.MOVEMENT_SCALE, frozen=frozen,
                                   init_params=init.get(exp4.MOVEMENT)),
        exp4.TARGETING: NodeLearner(algo, reward=exp4.shaped_targeting_reward,
                                    reward_scale=exp4.TARGETING_SCALE, frozen=frozen,
                                    init_params=init.get(exp4.TARGETING)),
    }
    return TreeLearningSetup(
        tree=nested_tree(memory=regime == "together_option"),
        env=env or training_worlds(HOUSE), blackboard=blackboard(), learners=learners,
        config=budget.tree_config("dqn"), mission_reward=built_reward)


@dataclass
class RegimeRun:
    """One regime trained on one seed: the nested tree's trainer and parameters, its curve
    (training missions finished against world ticks, pre-training included) and cost."""

    regime: str
    trainer: TreeTrainer
    params: dict[str, Any]
    curve: dict[str, list[float]]
    node_returns: dict[str, float]
    total_ticks: int
    seconds: float


def _curve(history: Mapping[str, np.ndarray], offset: int = 0) -> dict[str, list[float]]:
    steps, done = history.get("env_steps"), history.get("tree/mission/episode_return")
    if steps is None or done is None:
        return {"env_steps": [], "finished": []}
    ok = np.isfinite(done)
    return {"env_steps": (np.asarray(steps)[ok] + offset).tolist(),
            "finished": np.asarray(done)[ok].tolist()}


def _final_returns(history: Mapping[str, np.ndarray], names: Sequence[str],
                   tail: int = 10) -> dict[str, float]:
    out = {}
    for name in names:
        r = np.asarray(history.get(f"tree/{name}/episode_return", []), np.float64)
        r = r[np.isfinite(r)][-tail:]
        out[name] = float(np.mean(r)) if r.size else float("nan")
    return out


def train_regime(regime: str, budget: str | Budget, key: jax.Array, progress: bool = True
                 ) -> RegimeRun:
    """Train one regime for the budget's world ticks (staged: half pre-training, half the
    parent)."""
    budget = budget_of(budget)
    names = (PARENT, exp4.MOVEMENT, exp4.TARGETING)
    start = time.perf_counter()
    if regime != "staged":
        result = train_tree(regime_setup(regime, budget), key, progress=progress)
        ticks = int(result.state.env_steps)
        curve, returns = _curve(result.history), _final_returns(result.history, names)
    else:
        k_pre, k_parent = jax.random.split(key)
        half = replace_budget(budget, total_steps=max(budget.total_steps // 2, 1))
        pre = train_tree(pretrain_setup(half), k_pre, progress=progress)
        pretrained = {n: pre.params[n] for n in (exp4.MOVEMENT, exp4.TARGETING)}
        result = train_tree(regime_setup(regime, half, pretrained), k_parent, progress=progress)
        pre_ticks = int(pre.state.env_steps)
        ticks = pre_ticks + int(result.state.env_steps)
        first, second = _curve(pre.history), _curve(result.history, pre_ticks)
        curve = {k: first[k] + second[k] for k in first}
        returns = {**_final_returns(pre.history, names[1:]),
                   **_final_returns(result.history, names[:1])}
    jax.block_until_ready(result.params)
    return RegimeRun(regime, result.trainer, result.params, curve, returns, ticks,
                     time.perf_counter() - start)


def evaluate_regime(run: RegimeRun, missions: int, key: jax.Array, max_steps: int,
                    mode: str = "predict", validation_key: jax.Array | None = None
                    ) -> tuple[exp4.HouseEval, float | None, list[dict[str, Any]]]:
    """Missions of the trained nested tree on the walls house from nothing, and in "predict"
    mode the temperature it acted at: chosen on `validation_key`'s missions as Experiment 4
    chooses (`exp4.choose_temperature`; `exp4.EVAL_TEMPERATURE` without a key), with the
    candidates' summaries."""
    env = worlds(HOUSE)
    tree = compile_nested(env, memory=run.regime == "together_option",
                          policies=dict(run.trainer.tree.policies))
    evaluator = exp4.make_house_evaluator(tree, env, missions, int(max_steps), parent_choices)
    temperature, tried = None, []
    if mode == "predict":
        temperature = exp4.EVAL_TEMPERATURE
        if validation_key is not None:
            temperature, tried = exp4.choose_temperature(
                evaluator, lambda i, t: evaluation_params(run.trainer, run.params, mode, t), 1,
                validation_key, max_steps)
    params = evaluation_params(run.trainer, run.params, mode, temperature)
    return exp4.play_each(evaluator, [params], key)[0], temperature, tried


def parent_choices(out: Any, obs: Any) -> jax.Array:
    """Per tick: (*GatherOrBuild held Gather, held Build), for the evaluation's tallies."""
    del obs
    node = out.trace.learning[PARENT]
    return jnp.stack([node.ticked & (node.action == GATHER),
                      node.ticked & (node.action == BUILD)]).astype(jnp.int32)


def choice_shares(result: exp4.HouseEval) -> dict[str, float] | None:
    """The share of a mission's ticks *GatherOrBuild spent in each child, mean over missions."""
    if result.tallies is None:
        return None
    share = result.tallies / np.maximum(result.steps, 1)[:, None]
    return {"gather": round(float(share[:, GATHER].mean()), 3),
            "build": round(float(share[:, BUILD].mean()), 3)}


# ---------------------------------------------------------------- the experiment


def regime_row(run: RegimeRun, result: exp4.HouseEval, seed: int) -> dict[str, Any]:
    """A table row: `{"regime", "seed", "finished", "total_ticks", ...}`."""
    return {"regime": run.regime, "seed": seed, **result.summary(),
            "total_ticks": run.total_ticks, "train_seconds": round(run.seconds, 1),
            "parent_choice_share": choice_shares(result),
            "node_returns": {k: (None if not np.isfinite(v) else round(v, 2))
                             for k, v in run.node_returns.items()}}


def summary_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per regime: the mean finished fraction over seeds with its bootstrap interval."""
    out = []
    for regime in REGIMES:
        mine = [r for r in rows if r["regime"] == regime]
        if not mine:
            continue
        finished = np.concatenate([np.asarray(r["finished_missions"], np.float64)
                                   for r in mine])
        stats = row_statistics({"finished": finished}, finished > 0, len(mine))
        out.append({"regime": regime, "seeds": len(mine),
                    "total_ticks": int(np.mean([r["total_ticks"] for r in mine])), **stats})
    return out


def _temperature_text(t: float | None) -> str:
    return "-" if t is None else f"{t:g}"


def table_markdown(rows: Sequence[Mapping[str, Any]],
                   summary: Sequence[Mapping[str, Any]]) -> str:
    lines = ["| Regime | Seeds | Total ticks | Finished (mean over seeds) | 95% interval "
             "| Per seed |", "|" + "---|" * 6]
    for s in summary:
        iv = s["interval"]["finished"]
        per = ", ".join(f"{x:.2f}" for x in s["per_seed"]["finished"])
        lines.append(f"| {s['regime']} | {s['seeds']} | {s['total_ticks']:,} | "
                     f"{iv['mean']:.2f} | [{iv['low']:.2f}, {iv['high']:.2f}] | {per} |")
    lines += ["", "| Regime | Seed | Finished | Steps mean | Blocks placed mean | "
              "GatherOrBuild return | Movement return | Targeting return | "
              "Ticks in Gather / Build | Temperature |",
              "|" + "---|" * 10]
    for r in rows:
        nr = r["node_returns"]
        mean = r["steps"]["mean"]
        share = r.get("parent_choice_share")
        shares = "-" if share is None else f"{share['gather']:.2f} / {share['build']:.2f}"
        lines.append(f"| {r['regime']} | {r['seed']} | {r['finished']:.2f} | "
                     f"{'-' if mean is None else f'{mean:.0f}'} | "
                     f"{r['blocks_placed']['mean']:.1f} | {nr.get(PARENT)} | "
                     f"{nr.get(exp4.MOVEMENT)} | {nr.get(exp4.TARGETING)} | {shares} | "
                     f"{_temperature_text(r.get('eval_temperature'))} |")
    return "\n".join(lines) + "\n"


def target(summary: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    """Issue 16's target: together_option's mean finished fraction reaches staged's, on the
    same total ticks (staged's pre-training counted)."""
    by = {s["regime"]: s for s in summary}
    if "staged" not in by or "together_option" not in by:
        return None
    staged = by["staged"]["interval"]["finished"]["mean"]
    option = by["together_option"]["interval"]["finished"]["mean"]
    return {"together_option": option, "staged": staged, "met": bool(option >= staged),
            "same_ticks": by["staged"]["total_ticks"] == by["together_option"]["total_ticks"]}


def target_markdown(t: Mapping[str, Any] | None) -> str:
    if t is None:
        return ""
    return (f"\nTarget (together_option reaches staged on the same ticks): "
            f"{t['together_option']:.2f} against {t['staged']:.2f}, "
            f"{'met' if t['met'] else 'not met'}.\n")


def plot_curves(curves: Mapping[str, Sequence[Mapping[str, Any]]], path: Path,
                window: int = 10) -> Path:
    """The three regimes' training missions finished against world ticks (mean over seeds,
    the band their range)."""
    from train.io.plots import new_figure, save_figure

    fig, ax = new_figure()
    for regime, per_seed in curves.items():
        smoothed = []
        for c in per_seed:
            y = np.asarray(c["finished"], np.float64)
            if y.size == 0:
                continue
            k = max(1, min(window, y.size))
            smoothed.append((np.asarray(c["env_steps"]),
                             np.convolve(y, np.ones(k) / k, mode="same")))
        if not smoothed:
            continue
        grid = np.linspace(0, max(float(x[-1]) for x, _ in smoothed), 100)
        ys = np.stack([np.interp(grid, x, y) for x, y in smoothed])
        (line,) = ax.plot(grid, ys.mean(0), label=regime)
        ax.fill_between(grid, ys.min(0), ys.max(0), color=line.get_color(), alpha=0.2)
    ax.set_xlabel("world ticks (pre-training included)")
    ax.set_ylabel("training missions finished")
    if ax.lines:
        ax.legend()
    return save_figure(fig, path)


def write_results(out: Path, rows: list[dict[str, Any]], meta: Mapping[str, Any],
                  curves: Mapping[str, Sequence[Mapping[str, Any]]]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    summary = summary_rows(rows)
    conclusions = judge("appendix_a", [{"configuration": s["regime"], **s} for s in summary])
    (out / "table.json").write_text(json.dumps(
        {"meta": dict(meta), "summary": summary, "rows": rows, "target": target(summary),
         "conclusions": conclusions}, indent=1))
    (out / "table.md").write_text("**Appendix A (Figure 45): nested learning nodes**\n\n"
                                  + table_markdown(rows, summary)
                                  + target_markdown(target(summary))
                                  + conclusions_markdown(conclusions))
    (out / "curves.json").write_text(json.dumps(curves))
    if any(curves.values()):
        plot_curves(curves, out / "learning_curves.png")


def merge_results(out_dir: str | Path, parts: Sequence[str | Path]) -> list[dict[str, Any]]:
    """One table from runs of other seeds made apart (e.g. one process per seed): the rows and
    curves of each part's folder, in order, written under `out_dir`."""
    rows: list[dict[str, Any]] = []
    curves: dict[str, list[dict[str, Any]]] = {}
    meta: dict[str, Any] = {}
    for part in parts:
        table = json.loads((Path(part) / "table.json").read_text())
        meta = meta or dict(table["meta"])
        rows += table["rows"]
        for regime, per_seed in json.loads((Path(part) / "curves.json").read_text()).items():
            curves.setdefault(regime, []).extend(per_seed)
    meta["seeds"] = sorted({r["seed"] for r in rows})
    write_results(Path(out_dir), rows, meta, curves)
    return rows


def run_experiment(out_dir: str | Path, budget: str | Budget = "quick", seeds: int = SEEDS,
                   seed: int = 0, regimes: Sequence[str] = REGIMES, missions: int = MISSIONS,
                   progress: bool = True, command: str | None = None,
                   max_steps: int | None = None) -> list[dict[str, Any]]:
    """Train every regime on seeds `seed..seed+seeds-1`, evaluate each on the same missions,
    write `table.json`, `table.md`, `curves.json` and `learning_curves.png` under `out_dir`."""
    unknown = [r for r in regimes if r not in REGIMES]
    if unknown:
        raise ExperimentError(f"unknown regimes {unknown}; known: {REGIMES}")
    if isinstance(seeds, bool) or int(seeds) != seeds or seeds < 1:
        raise ExperimentError(f"seeds must be a whole number >= 1, got {seeds!r}")
    if max_steps is None:
        max_steps = exp4.EVAL_STEPS.get(budget if isinstance(budget, str) else "full", 30_000)
    budget = budget_of(budget)
    out = Path(out_dir)
    meta = {"experiment": "appendix_a", "scenario": "house_building", "house": HOUSE,
            "budget": budget.__dict__, "seeds": list(range(seed, seed + int(seeds))),
            "missions": missions, "eval_max_steps": max_steps, "option_ticks": OPTION_TICKS,
            "command": command}
    rows: list[dict[str, Any]] = []
    curves: dict[str, list[dict[str, Any]]] = {r: [] for r in regimes}
    k_eval = jax.random.key(EVAL_SEED)  # the same missions for every regime and seed
    k_validate = jax.random.fold_in(k_eval, 1)
    for s in range(seed, seed + int(seeds)):
        for regime in regimes:
            run = train_regime(regime, budget, jax.random.key(s), progress)
            result, temperature, tried = evaluate_regime(run, missions, k_eval, max_steps,
                                                         budget.eval_mode, k_validate)
            row = regime_row(run, result, s)
            row["eval_temperature"] = temperature
            row["temperature_validation"] = tried
            row["finished_missions"] = np.asarray(result.finished, bool).tolist()
            rows.append(row)
            curves[regime].append(run.curve)
            write_results(out, rows, meta, curves)
            print(f"{regime:>16} seed {s}: finished {row['finished']:.2f}  blocks "
                  f"{row['blocks_placed']['mean']:.1f}  ticks {run.total_ticks}  "
                  f"({run.seconds:.0f} s)", flush=True)
    return rows


__all__ = [
    "BUILD", "GATHER", "HOUSE", "OPTION_TICKS", "PARENT", "PARENT_LEARNING_STARTS", "REGIMES",
    "RegimeRun", "blackboard",
    "build_child", "built_reward", "choice_shares", "chosen_goal", "compile_nested",
    "evaluate_regime", "gather_child", "gather_or_build", "merge_results", "nested_tree",
    "parent_choices", "parent_learner", "parent_observation", "pretrain_setup", "regime_row",
    "regime_setup", "run_experiment", "summary_rows", "table_markdown", "target",
    "target_markdown", "train_regime", "watcher", "write_results",
]

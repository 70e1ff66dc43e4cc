"""Experiment 4 (Section 7, Table 8): building a house with *Movement and *Targeting trained at
once, inside one tree.

    rows = run_experiment("results/exp4", budget="quick")

- `plan(learned)`: Figures 37-40 (Manual) or 41-42 (learned) with the moves and aims as
  markers (`train.thesis.house_leaves`); `manual_tree()`, `learned_tree()`: the plan beside its
  motor layer (the manual moves, or one `*Movement` and one `*Targeting` node);
- `learning_setup(budget)`: both nodes trained in the same rollout, each with its own DQN
  (MLP 128-64-32), replay and optimiser (`train.nodes.trainer`);
- `evaluate(tree, params, worlds, n, key)`: missions finished, steps, blocks placed, deaths;
- `run_experiment(out)`: trains the learned tree once (on walls and roof), evaluates Manual and
  Learned on the walls-only and the full house, and writes `table.md`, `table.json`,
  `curves.json`, `learning_curves.png` (Figure 43) and `steps.png` (Figure 44) under `out`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxbt import CompiledTree, Fallback, LearningAction, Node, Parallel, Sequence, compile
from sims import commands
from train.algos.dqn import DQNConfig
from train.envs.worlds import SimWorlds
from train.nodes.learners import NodeLearner
from train.nodes.trainer import TreeLearningSetup, TreeTrainer, train_tree
from train.thesis.budgets import Budget, ExperimentError, budget_of
from train.thesis.exp1 import dqn_algorithm, evaluation_params
from train.thesis.house_leaves import (
    AIM,
    GOAL,
    blackboard,
    house_actions,
    house_conditions,
    manual_move,
)
from train.thesis.house_worlds import HOUSES, training_worlds, worlds
from train.thesis.rewards import movement_reward, shaped_targeting_reward
from train.thesis.spaces import house_actions as node_actions
from train.thesis.spaces import movement_observation, targeting_observation

MOVEMENT, TARGETING = "Movement", "Targeting"
CONFIGURATIONS = ("Manual", "Learned")
MISSIONS = 25
"""Table 8's evaluation missions per configuration and house."""

EVAL_STEPS = {"full": 30_000, "quick": 12_000, "demo": 12_000, "tiny": 300}
"""The longest evaluation mission per budget (the scenario's own limit for 'full')."""


# ---------------------------------------------------------------- trees


def gather(c: Mapping[str, Node], a: Mapping[str, Node]) -> Node:
    """Figure 39 (41): pick up the log lying near, mine the log in reach, move to the known log,
    find one."""
    return Fallback([
        Sequence([c["log lying near?"], a["move to item"]]),
        Sequence([c["log within 3.5?"], a["select tool"], a["mine block"]]),
        Sequence([a["know log?"], a["move to known log"]]),
        Sequence([c["log seen?"], a["find log"]]),
    ], name="Gather: log")


def place(c: Mapping[str, Node], a: Mapping[str, Node], learned: bool) -> Node:
    """Figure 40: select, move to p (slowly when close), jump, look down, place; Figure 42
    (learned): select, move to the stand point (`sims.house.stand_point`: the support face in
    plain view), aim at the face, place."""
    select = Fallback([c["b selected?"], a["select b"]])
    if learned:
        return Sequence([select, Fallback([c["at stand?"], a["move to stand"]]),
                         Fallback([c["target aimed?"], a["aim at face"]]), a["place"]],
                        name="Place: b at p")
    move = Fallback([c["at p?"], Sequence([c["close to p?"], a["move slowly to p"]]),
                     a["move to p"]])
    return Sequence([select, move, a["jump"], a["look down"], a["place"]], name="Place: b at p")


def plan(learned: bool = False) -> Node:
    """Figure 37 with Figures 38-40 (41-42 when `learned`): enough logs? else Gather; door
    crafted? else craft it (logs -> planks -> door); Build the next blueprint block."""
    c, a = house_conditions(), house_actions()
    craft_door = Fallback([Sequence([c["has 6 planks?"], a["craft door"]]), a["craft planks"]],
                          name="Craft door")
    build = Fallback([
        c["block at p is b?"],
        Sequence([c["has b?"], place(c, a, learned)]),
        Sequence([c["has source of b?"], a["craft b"]]),
        gather(c, a),
    ], name="Build: next block")
    return Sequence([Fallback([c["enough logs?"], gather(c, a)]),
                     Fallback([c["door crafted?"], craft_door]), build], name="house plan")


def _on_marker(entry: str, node: Node, name: str) -> Node:
    from jaxbt import IsKnown

    return Sequence([IsKnown(entry, name=f"{entry} set?"), node], name=name)


def manual_tree() -> Node:
    """Figures 37-40: the plan beside the manual move (the goal the plan set this tick)."""
    return Parallel([plan(False), _on_marker(GOAL, manual_move(), "move")], threshold=1,
                    name="Manual house")


def movement_node() -> LearningAction:
    return LearningAction(MOVEMENT, node_actions(targeting=False), movement_observation())


def targeting_node() -> LearningAction:
    return LearningAction(TARGETING, node_actions(targeting=True), targeting_observation())


def learned_tree() -> Node:
    """Figures 41-42: the plan beside *Movement (on the goal) and *Targeting (on the aim)."""
    return Parallel([plan(True), _on_marker(GOAL, movement_node(), "move"),
                     _on_marker(AIM, targeting_node(), "aim")], threshold=1,
                    name="Learned house")


def compile_house(tree: Node, env: SimWorlds, policies: Mapping[str, Any] | None = None
                  ) -> CompiledTree:
    return compile(tree, obs=env.example_obs(), command=commands.noop(),
                   blackboard=blackboard(), policies=policies, name="house")


# ---------------------------------------------------------------- learning


def house_dqn(budget: Budget) -> DQNConfig:
    """Experiment 1's DQN with Section 7.2's MLP 128-64-32."""
    return dqn_algorithm(budget).replace(widths=(128, 64, 32))


MOVEMENT_SCALE = 0.1
TARGETING_SCALE = 0.01
"""Reward scales: Movement's per-tick terms are ~1, Targeting's events +-1000s."""


def learning_setup(budget: str | Budget, env: SimWorlds | None = None) -> TreeLearningSetup:
    """The learned tree, its worlds and both nodes' learners: one rollout, two DQNs. Targeting
    learns from Table 7's row plus the aim shaping (`rewards.shaped_targeting_reward`): on the
    sparse row alone it places no block at the quick budget."""
    budget = budget_of(budget)
    algo = house_dqn(budget)
    return TreeLearningSetup(
        tree=learned_tree(), env=env or training_worlds("roof"), blackboard=blackboard(),
        learners={MOVEMENT: NodeLearner(algo, reward=movement_reward,
                                        reward_scale=MOVEMENT_SCALE),
                  TARGETING: NodeLearner(algo, reward=shaped_targeting_reward,
                                         reward_scale=TARGETING_SCALE)},
        config=budget.tree_config("dqn"))


# ---------------------------------------------------------------- evaluation


class HouseEval(NamedTuple):
    """Per mission: finished (house built), ticks taken, blueprint blocks placed, died."""

    finished: np.ndarray
    steps: np.ndarray
    blocks_placed: np.ndarray
    died: np.ndarray

    def summary(self) -> dict[str, Any]:
        def stats(v):
            if len(v) == 0:
                return {"max": None, "min": None, "mean": None}
            return {"max": float(np.max(v)), "min": float(np.min(v)), "mean": float(np.mean(v))}
        return {"missions": len(self.finished), "finished": float(np.mean(self.finished)),
                "steps": stats(self.steps[self.finished]),
                "mission_steps": self.steps.tolist(),
                "blocks_placed": stats(self.blocks_placed), "deaths": int(np.sum(self.died))}


def make_house_evaluator(tree: CompiledTree, env: SimWorlds, n: int, max_steps: int):
    """A jitted `evaluate(params, key) -> (built, steps, placed, died)` over n missions."""
    tick = jax.vmap(tree.tick, in_axes=(None, 0, 0, 0))
    total = int(jnp.sum(env.params.blueprint_cells >= 0))

    @jax.jit
    def evaluate(params, key):
        k_reset, k_run = jax.random.split(key)
        obs, world = jax.vmap(env.reset)(jax.random.split(k_reset, n))
        state = jax.vmap(lambda _: tree.init())(jnp.arange(n))
        f = jnp.zeros((n,), bool)
        z = jnp.zeros((n,), jnp.int32)

        def body(s):
            obs, world, state, key, done, built, died, steps, placed, t = s
            key, k_tick = jax.random.split(key)
            out = tick(params, state, obs, jax.random.split(k_tick, n))
            nobs, nworld, _, term, trunc, _ = jax.vmap(env.step)(
                jax.random.split(key, n), world, out.command)
            live = ~done
            steps = steps + live
            dead = (nobs["health"] <= 0) | nobs["agent_died"]
            ended = live & (term | trunc | (steps >= max_steps))
            return (nobs, nworld, out.state, key, done | ended,
                    built | (live & nobs["house_built"]), died | (live & dead), steps,
                    jnp.where(live, total - nobs["blocks_left"], placed), t + 1)

        s = (obs, world, state, k_run, f, f, f, z, z, jnp.zeros((), jnp.int32))
        s = jax.lax.while_loop(lambda s: (~s[4].all()) & (s[9] < max_steps), body, s)
        return s[5], s[7], s[8], s[6]

    return evaluate


def evaluate(tree: CompiledTree, params: Any, env: SimWorlds, n: int, key: jax.Array,
             max_steps: int | None = None) -> HouseEval:
    """Play n missions of `tree` in parallel (each ends when built, dead or at the limit)."""
    limit = int(env.time_limit if max_steps is None else max_steps)
    built, steps, placed, died = jax.device_get(
        make_house_evaluator(tree, env, n, limit)(params, key))
    return HouseEval(np.asarray(built, bool), np.asarray(steps, np.int64),
                     np.asarray(placed, np.int64), np.asarray(died, bool))


# ---------------------------------------------------------------- running


@dataclass
class Trained:
    """The learned tree after training: trainer, parameters, curves and time."""

    trainer: TreeTrainer
    params: dict[str, Any]
    curves: dict[str, dict[str, list[float]]]
    steps: int
    seconds: float


def curves_of(history: Mapping[str, np.ndarray]) -> dict[str, dict[str, list[float]]]:
    """Figure 43: each node's mean episode return per update against world ticks."""
    steps = history.get("env_steps")
    out = {}
    for name in (MOVEMENT, TARGETING):
        ret = history.get(f"tree/{name}/episode_return")
        if ret is None or steps is None:
            continue
        ok = np.isfinite(ret)
        out[name] = {"env_steps": steps[ok].tolist(), "episode_return": ret[ok].tolist()}
    return out


def train(budget: str | Budget, key: jax.Array, log_dir: str | Path | None = None,
          progress: bool = True) -> Trained:
    """Train both nodes of the learned tree at once (walls and roof, random layouts)."""
    setup = learning_setup(budget)
    start = time.perf_counter()
    result = train_tree(setup, key, log_dir=log_dir, progress=progress)
    jax.block_until_ready(result.params)
    return Trained(result.trainer, result.params, curves_of(result.history),
                   int(result.state.env_steps), time.perf_counter() - start)


def tree_for(configuration: str, trained: Trained | None, env: SimWorlds,
             mode: str = "predict") -> tuple[CompiledTree, Any]:
    """The compiled tree and tick parameters of a configuration (Learned acts as `mode`
    says: `Budget.eval_mode`)."""
    if configuration == "Manual":
        return compile_house(manual_tree(), env), {}
    if trained is None:
        raise ExperimentError("the Learned configuration needs a trained tree")
    policies = dict(trained.trainer.tree.policies)
    return compile_house(learned_tree(), env, policies), evaluation_params(
        trained.trainer, trained.params, mode)


def table_markdown(rows: list[dict[str, Any]]) -> str:
    """Table 8's layout with the finished fraction, blocks placed and deaths."""
    def f(x):
        return "-" if x is None else f"{x:.1f}"
    lines = ["| Configuration | House | Missions | Finished | Steps max | Steps min | Steps mean "
             "| Blocks placed mean | Deaths |", "|" + "---|" * 9]
    for r in rows:
        s, b = r["steps"], r["blocks_placed"]
        lines.append(f"| {r['configuration']} | {r['house']} | {r['missions']} | "
                     f"{r['finished']:.2f} | {f(s['max'])} | {f(s['min'])} | {f(s['mean'])} | "
                     f"{f(b['mean'])} | {r['deaths']} |")
    return "\n".join(lines) + "\n"


def write_results(out: Path, rows: list[dict[str, Any]], meta: Mapping[str, Any],
                  curves: Mapping[str, Any] | None = None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text("**Experiment 4 (Table 8)**\n\n" + table_markdown(rows))
    (out / "table.json").write_text(json.dumps({"meta": dict(meta), "rows": rows}, indent=1))
    if curves:
        (out / "curves.json").write_text(json.dumps(curves))
        plot_curves(curves, out / "learning_curves.png")
    if rows:
        plot_steps(rows, out / "steps.png")


def plot_steps(rows: list[dict[str, Any]], path: Path) -> Path:
    """Figure 44: the evaluation missions' steps (finished or not) per configuration and
    house."""
    from train.io.plots import new_figure, save_figure

    fig, ax = new_figure(max(4.0, 1.2 * len(rows)), 4.0)
    ax.boxplot([r.get("mission_steps") or [0] for r in rows], showmeans=True)
    ax.set_xticks(range(1, len(rows) + 1), [f"{r['configuration']}\n{r['house']}" for r in rows])
    ax.set_ylabel("steps per mission")
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)


def plot_curves(curves: Mapping[str, Any], path: Path) -> Path:
    """Figure 43: each learning node's episode return against world ticks."""
    from train.io.plots import new_figure, save_figure

    fig, ax = new_figure()
    for name, c in curves.items():
        ax.plot(c["env_steps"], c["episode_return"], label=f"*{name}")
    ax.set_xlabel("world ticks")
    ax.set_ylabel("mean episode return")
    ax.legend()
    return save_figure(fig, path)


def run_experiment(out_dir: str | Path, budget: str | Budget = "full", seed: int = 0,
                   missions: int = MISSIONS, progress: bool = True,
                   command: str | None = None, max_steps: int | None = None
                   ) -> list[dict[str, Any]]:
    """Train the learned tree, evaluate Manual and Learned on both houses (missions capped at
    `max_steps`, default `EVAL_STEPS` of a named budget), write the folder."""
    if max_steps is None:
        max_steps = EVAL_STEPS.get(budget if isinstance(budget, str) else "full", 30_000)
    budget = budget_of(budget)
    out = Path(out_dir)
    meta = {"experiment": "exp4", "scenario": "house_building", "budget": budget.__dict__,
            "seed": seed, "eval_max_steps": max_steps, "command": command}
    k_train, k_eval = jax.random.split(jax.random.key(seed))
    trained = train(budget, k_train, out / "logs", progress)
    meta["training_steps"] = trained.steps
    meta["train_seconds"] = round(trained.seconds, 1)
    rows = []
    for house in HOUSES:
        env = worlds(house)
        for name in CONFIGURATIONS:
            tree, params = tree_for(name, trained, env, budget.eval_mode)
            result = evaluate(tree, params, env, missions, k_eval, max_steps)
            rows.append({"configuration": name, "house": house, **result.summary()})
            write_results(out, rows, meta, trained.curves)
            r = rows[-1]
            print(f"{name:>8} {house:>5}: finished {r['finished']:.2f}  steps "
                  f"{r['steps']['mean']}  blocks {r['blocks_placed']['mean']:.1f}  deaths "
                  f"{r['deaths']}", flush=True)
    return rows


__all__ = [
    "CONFIGURATIONS", "EVAL_STEPS", "HOUSES", "MISSIONS", "MOVEMENT", "TARGETING", "HouseEval",
    "Trained", "compile_house", "curves_of", "evaluate", "gather", "house_dqn", "learned_tree",
    "learning_setup", "make_house_evaluator", "manual_tree", "movement_node", "place", "plan",
    "plot_steps", "run_experiment", "table_markdown", "targeting_node", "train", "tree_for",
    "worlds", "write_results",
]

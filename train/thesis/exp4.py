"""Experiment 4 (Section 7, Table 8): building a house with *Movement and *Targeting trained at
once, inside one tree.

    rows = run_experiment("results/exp4", budget="quick")

- `plan(learned)`: Figures 37-40 (Manual) or 41-42 (learned) with the moves and aims as
  markers (`train.thesis.house_leaves`); `manual_tree()`, `learned_tree()`: the plan beside its
  motor layer (the manual moves, or one `*Movement` and one `*Targeting` node);
- `learning_setup(budget)`: both nodes trained in the same rollout, each with its own DQN
  (MLP 128-64-32), replay and optimiser (`train.nodes.trainer`);
- `evaluate(tree, params, worlds, n, key)`: missions finished, steps, blocks placed, deaths;
  `evaluate_each` the same missions for each seed's parameters; `phase_tally` counts where the
  ticks go (moving for logs, moving to the place, aiming, mining);
- `run_experiment(out, seeds=N)`: trains the learned tree (on walls and roof; N seeds together,
  `train.nodes.seeds`; each seed keeps the parameters that built the roof best on validation
  missions during training, `house_validation`), evaluates Manual once and each Learned
  seed on the same missions of the walls-only and the full house (Learned at the temperature
  `choose_temperature` picks on validation missions), and writes `table.md`, `table.json`
  (rows per seed and with 95% intervals, `train.thesis.stats`, and the thesis's claims judged
  on them, `conclusions.CLAIMS["exp4"]`), `curves.json`, `learning_curves.png` (Figure 43)
  and `steps.png` (Figure 44) under `out`.

Departures from the thesis: Targeting learns from Table 7's row plus an aim shaping term;
training missions start part-way through the house (`house_worlds`); Learned's evaluation
temperature is chosen per run and house on validation missions (`choose_temperature`).
"""

from __future__ import annotations

import itertools
import json
import time
from collections.abc import Callable, Mapping
from collections.abc import Sequence as SequenceT
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxbt import (
    CompiledTree,
    Entry,
    Fallback,
    LearningAction,
    Node,
    Parallel,
    Sequence,
    compile,
)
from sims import commands
from train.algos.dqn import DQNConfig
from train.envs.worlds import SimWorlds
from train.nodes.learners import NodeLearner
from train.nodes.policies import export_policy, import_policy
from train.nodes.seeds import seed_path, split_keys, stack_seeds, take_seed, train_seeds
from train.nodes.trainer import TreeLearningSetup, TreeTrainer, make_tree_trainer
from train.nodes.validation import Validation, ValidationRecord
from train.thesis.budgets import Budget, ExperimentError, budget_of
from train.thesis.conclusions import conclusions_markdown, judge
from train.thesis.exp1 import (
    PREDICT_TEMPERATURE,
    VALIDATION_STREAM,
    as_seed_keys,
    check_temperature,
    dqn_algorithm,
    evaluation_params,
    experiment_keys,
    validation_json,
)
from train.thesis.house_leaves import (
    AIM,
    GOAL,
    house_actions,
    house_conditions,
    manual_move,
)
from train.thesis.house_leaves import blackboard as house_blackboard
from train.thesis.house_worlds import HOUSES, training_worlds, worlds
from train.thesis.report import merge_curves, validation_markdown
from train.thesis.rewards import movement_reward, shaped_targeting_reward
from train.thesis.spaces import house_actions as node_actions
from train.thesis.spaces import movement_observation, targeting_observation
from train.thesis.stats import LEVEL, METHOD, Interval, bootstrap_interval, row_statistics

MOVEMENT, TARGETING = "Movement", "Targeting"
NODES = (MOVEMENT, TARGETING)
"""The learned tree's learning nodes."""
CONFIGURATIONS = ("Manual", "Learned")
MISSIONS = 25
"""Table 8's evaluation missions per configuration and house."""

EVAL_TEMPERATURE = PREDICT_TEMPERATURE
"""The DQN nodes' softmax temperature in evaluation (`Budget.eval_mode` "predict") when none is
chosen (`tree_for`'s default)."""

EVAL_TEMPERATURES = (1.0, 2.0, 4.0, 8.0)
"""The candidates `choose_temperature` tries, in the nodes' (scaled) Q units: greedy, the
nodes loop at a face or in a pit, and how much noise breaks the loops is a property of the
trained Q-values, so each run picks it on validation missions, not on the table's."""

NODE_TEMPERATURES = {MOVEMENT: (1.0, 2.0, 4.0, 8.0), TARGETING: (2.0, 8.0, 16.0)}
"""Per learning node, the temperatures `run_experiment` combines into its candidates
(`temperature_grid`): the nodes' Q-values have their own scales (Table 7's rewards, scaled by
`MOVEMENT_SCALE` and `TARGETING_SCALE`), so one temperature for both is either too cold for
Targeting's loops or random walk for Movement; the roof's aim from below loops more."""

HOUSE_OBJECTIVES = {"walls": "censored_steps", "roof": "finished"}
"""How each house's validation picks Learned's temperatures, after that house's target: the
walls' counts steps (the fewest per mission, an unfinished one at the limit: the expected time
to build), the roof's counts missions finished."""

Temperature = float | Mapping[str, float]
"""An evaluation temperature: one for every DQN node, or one per node name."""

EVAL_STEPS = {"full": 30_000, "quick": 12_000, "demo": 12_000, "tiny": 300}
"""The longest evaluation mission per budget (the scenario's own limit for 'full')."""

TRAIN_WORLDS = 512
"""Worlds the house trains over at a named budget ('tiny' keeps its own): at the same ticks and
gradient steps, 512 worlds finish the walls in fewer steps than 128 or 256 (the target network
is copied after more gradient steps), and as often; 1024 finish fewer; at 524k ticks the roof
finishes less often than over 128 (docs/results.md)."""


def house_budget(budget: str | Budget) -> Budget:
    """The house's training budget: a named one over `TRAIN_WORLDS` worlds ('tiny' as it is),
    a `Budget` as given."""
    if isinstance(budget, Budget):
        return budget
    named = budget_of(budget)
    if budget == "tiny":
        return named
    return replace(named, num_worlds=TRAIN_WORLDS, pool_size=TRAIN_WORLDS)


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


def on_marker(entry: str, node: Node, name: str) -> Node:
    """`node` ticked only while the blackboard `entry` is set (the plan's goal or aim)."""
    from jaxbt import IsKnown

    return Sequence([IsKnown(entry, name=f"{entry} set?"), node], name=name)


def manual_tree() -> Node:
    """Figures 37-40: the plan beside the manual move (the goal the plan set this tick)."""
    return Parallel([plan(False), on_marker(GOAL, manual_move(), "move")], threshold=1,
                    name="Manual house")


def movement_node() -> LearningAction:
    return LearningAction(MOVEMENT, node_actions(targeting=False), movement_observation())


def targeting_node() -> LearningAction:
    return LearningAction(TARGETING, node_actions(targeting=True), targeting_observation())


def learned_tree() -> Node:
    """Figures 41-42: the plan beside *Movement (on the goal) and *Targeting (on the aim)."""
    return Parallel([plan(True), on_marker(GOAL, movement_node(), "move"),
                     on_marker(AIM, targeting_node(), "aim")], threshold=1,
                    name="Learned house")


def compile_house(tree: Node, env: SimWorlds, policies: Mapping[str, Any] | None = None,
                  blackboard: SequenceT[Entry] | None = None, name: str = "house") -> CompiledTree:
    """A house tree compiled over `env`'s observation (the house blackboard unless given)."""
    return compile(tree, obs=env.example_obs(), command=commands.noop(),
                   blackboard=house_blackboard() if blackboard is None else blackboard,
                   policies=policies, name=name)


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
    budget = house_budget(budget)
    algo = house_dqn(budget)
    return TreeLearningSetup(
        tree=learned_tree(), env=env or training_worlds("roof"), blackboard=house_blackboard(),
        learners={MOVEMENT: NodeLearner(algo, reward=movement_reward,
                                        reward_scale=MOVEMENT_SCALE),
                  TARGETING: NodeLearner(algo, reward=shaped_targeting_reward,
                                         reward_scale=TARGETING_SCALE)},
        config=budget.tree_config("dqn"))


# ---------------------------------------------------------------- evaluation


class HouseEval(NamedTuple):
    """Per mission: finished (house built), ticks taken, blueprint blocks placed, died; and
    `tallies` (missions, k) when the evaluator was given a per-tick tally (else None)."""

    finished: np.ndarray
    steps: np.ndarray
    blocks_placed: np.ndarray
    died: np.ndarray
    tallies: np.ndarray | None = None

    def summary(self) -> dict[str, Any]:
        def stats(v):
            if len(v) == 0:
                return {"max": None, "min": None, "mean": None}
            return {"max": float(np.max(v)), "min": float(np.min(v)), "mean": float(np.mean(v))}
        return {"missions": len(self.finished), "finished": float(np.mean(self.finished)),
                "steps": stats(self.steps[self.finished]),
                "mission_steps": self.steps.tolist(),
                "blocks_placed": stats(self.blocks_placed), "deaths": int(np.sum(self.died))}


Tally = Callable[[Any, Any], jax.Array]
"""`tally(tick_output, obs) -> (k,)` numbers of one world's tick, summed over a mission's
live ticks by the evaluator (e.g. which child a learning control node chose)."""

Evaluator = Callable[[Any, jax.Array], tuple[jax.Array, ...]]
"""`make_house_evaluator`'s `evaluate(params, key)`."""


PHASES = ("move for logs", "move to place", "aim", "mine")
"""`phase_tally`'s phases of a house mission; the ticks in none craft, select or place."""


def phase_tally(tree: CompiledTree) -> Tally:
    """A tally of which phase (`PHASES`, one-hot) a Manual or Learned tree's tick is in: its
    motor layer moving toward a gather goal or toward the place (the stand point; Manual's p),
    aiming (*Targeting; Manual's jump and look down), mining: where a mission's steps go."""
    names = [n.name for n in tree.nodes]
    learned = MOVEMENT in names
    groups = {"mover": (MOVEMENT,) if learned else ("move to goal",),
              "to place": ("move to stand",) if learned else ("move to p", "move slowly to p"),
              "aim": (TARGETING,) if learned else ("jump", "look down"),
              "mine": ("mine block",)}
    index = {}
    for group, wanted in groups.items():
        index[group] = jnp.asarray([i for i, n in enumerate(names) if n in wanted], jnp.int32)
        if index[group].size == 0:
            raise ExperimentError(f"phase_tally: the tree {tree.root.name!r} has no node named "
                                  f"any of {wanted} (a Manual or Learned house tree is needed)")

    def tally(out, obs):
        del obs
        ticked = out.trace.ticked
        moving = jnp.any(ticked[index["mover"]])
        to_place = jnp.any(ticked[index["to place"]])
        return jnp.stack([moving & ~to_place, moving & to_place,
                          jnp.any(ticked[index["aim"]]) & ~moving,
                          jnp.any(ticked[index["mine"]])]).astype(jnp.int32)
    return tally


def phase_ticks(evals: SequenceT[HouseEval]) -> dict[str, Any] | None:
    """Mean ticks per finished mission in each of `PHASES` (the evaluations' tallies made by
    `phase_tally`), over every seed's finished missions and per seed; None without tallies."""
    if not evals or any(e.tallies is None for e in evals):
        return None

    def means(tallies, finished):
        if not finished.any():
            return None
        return {p: round(float(v), 1) for p, v in zip(PHASES, tallies[finished].mean(0),
                                                      strict=True)}
    pooled = pool(evals)
    return {**(means(pooled.tallies, pooled.finished) or dict.fromkeys(PHASES)),
            "per_seed": [means(e.tallies, e.finished) for e in evals]}


def make_house_evaluator(tree: CompiledTree, env: SimWorlds, n: int, max_steps: int,
                         tally: Tally | None = None):
    """A jitted `evaluate(params, key) -> (built, steps, placed, died[, tallies])` over n
    missions; the tallies only when `tally` is given."""
    # jitted so that sizing the tallies' carry below and the loop body share one trace
    tick = jax.jit(jax.vmap(tree.tick, in_axes=(None, 0, 0, 0)))
    total = int(jnp.sum(env.params.blueprint_cells >= 0))
    tally_each = None if tally is None else jax.vmap(tally)

    @jax.jit
    def evaluate(params, key):
        k_reset, k_run = jax.random.split(key)
        obs, world = jax.vmap(env.reset)(jax.random.split(k_reset, n))
        state = jax.vmap(lambda _: tree.init())(jnp.arange(n))
        f = jnp.zeros((n,), bool)
        z = jnp.zeros((n,), jnp.int32)

        def body(s):
            obs, world, state, key, done, built, died, steps, placed, t, counts = s
            key, k_tick = jax.random.split(key)
            out = tick(params, state, obs, jax.random.split(k_tick, n))
            nobs, nworld, _, term, trunc, _ = jax.vmap(env.step)(
                jax.random.split(key, n), world, out.command)
            live = ~done
            if tally_each is not None:
                counts = counts + jnp.where(live[:, None], tally_each(out, obs), 0)
            steps = steps + live
            dead = (nobs["health"] <= 0) | nobs["agent_died"]
            ended = live & (term | trunc | (steps >= max_steps))
            return (nobs, nworld, out.state, key, done | ended,
                    built | (live & nobs["house_built"]), died | (live & dead), steps,
                    jnp.where(live, total - nobs["blocks_left"], placed), t + 1, counts)

        counts = ()
        if tally_each is not None:
            example = jax.eval_shape(lambda: tally_each(tick(params, state, obs, jax.random.split(
                k_run, n)), obs))
            counts = jnp.zeros(example.shape, example.dtype)
        s = (obs, world, state, k_run, f, f, f, z, z, jnp.zeros((), jnp.int32), counts)
        s = jax.lax.while_loop(lambda s: (~s[4].all()) & (s[9] < max_steps), body, s)
        if tally_each is None:
            return s[5], s[7], s[8], s[6]
        return s[5], s[7], s[8], s[6], s[10]

    return evaluate


def evaluate(tree: CompiledTree, params: Any, env: SimWorlds, n: int, key: jax.Array,
             max_steps: int | None = None, tally: Tally | None = None) -> HouseEval:
    """Play n missions of `tree` in parallel (each ends when built, dead or at the limit)."""
    return evaluate_each(tree, [params], env, n, key, max_steps, tally)[0]


def evaluate_each(tree: CompiledTree, params: SequenceT[Any], env: SimWorlds, n: int,
                  key: jax.Array, max_steps: int | None = None, tally: Tally | None = None
                  ) -> list[HouseEval]:
    """`evaluate` of each seed's tick parameters on the same n missions (one key), with one
    compiled evaluator run seed after seed (as `train.nodes.seeds.evaluate_seeds` does for the
    fight experiments), so each seed's result is what evaluating it alone gives."""
    limit = int(env.time_limit if max_steps is None else max_steps)
    return play_each(make_house_evaluator(tree, env, n, limit, tally), params, key)


def play_each(run: Evaluator, params: SequenceT[Any], key: jax.Array) -> list[HouseEval]:
    """Each seed's tick parameters through one evaluator (`make_house_evaluator`) on its
    missions drawn from `key`, seed after seed."""
    out = []
    for p in params:
        built, steps, placed, died, *counts = jax.device_get(run(p, key))
        out.append(HouseEval(np.asarray(built, bool), np.asarray(steps, np.int64),
                             np.asarray(placed, np.int64), np.asarray(died, bool),
                             np.asarray(counts[0]) if counts else None))
    return out


def pool(evals: SequenceT[HouseEval]) -> HouseEval:
    """Per-seed evaluations as one, seed-major."""
    return HouseEval(*(None if any(getattr(e, f) is None for e in evals)
                       else np.concatenate([np.asarray(getattr(e, f)) for e in evals])
                       for f in HouseEval._fields))


def house_row(configuration: str, house: str, evals: SequenceT[HouseEval]) -> dict[str, Any]:
    """table.json's row of one configuration and house over its seeds' missions (pooled,
    seed-major): Table 8's figures, then per seed and with intervals (`stats.row_statistics`:
    "finished", "steps" per mission, a mission not finished counting the limit, and
    "blocks_placed"), each seed's mean steps of its finished missions, and where the finished
    missions' ticks went (`phase_ticks`) when the evaluations carry `phase_tally`'s tallies."""
    pooled = pool(evals)
    row = {"configuration": configuration, "house": house, **pooled.summary(),
           "missions": len(evals[0].finished)}
    row.update(row_statistics({"finished": pooled.finished.astype(np.float64),
                               "steps": pooled.steps, "blocks_placed": pooled.blocks_placed},
                              pooled.finished, len(evals)))
    row["per_seed"]["finished_steps"] = [
        round(float(np.mean(e.steps[e.finished])), 1) if e.finished.any() else None
        for e in evals]
    if pooled.finished.any():
        grid = (len(evals), -1)
        row["interval"]["finished_steps"] = bootstrap_interval(
            pooled.steps.reshape(grid), where=pooled.finished.reshape(grid)).rounded()
    phases = phase_ticks(evals)
    if phases is not None:
        row["phase_ticks"] = phases
    return row


def row_name(row: Mapping[str, Any]) -> str:
    """A row's name in the conclusions (`conclusions.CLAIMS["exp4"]`): "Learned roof"."""
    return f"{row['configuration']} {row['house']}"


def exp4_conclusions(rows: SequenceT[Mapping[str, Any]]) -> list[dict[str, str]]:
    """The thesis's Experiment 4 claims judged on the rows' intervals."""
    return judge("exp4", [{**r, "configuration": row_name(r)} for r in rows if "interval" in r])


# ---------------------------------------------------------------- running


@dataclass
class Trained:
    """The learned tree after training: trainer, the first seed's parameters (what a one-seed
    run gives), curves (merged over seeds) and time; `all_params` every seed's parameters with
    a leading seed axis (`train.nodes.seeds`), `seeds` their number; `validation` the scores
    the parameters were picked by (`house_validation`), when the run validated."""

    trainer: TreeTrainer
    params: dict[str, Any]
    curves: dict[str, dict[str, Any]]
    steps: int
    seconds: float
    all_params: dict[str, Any] | None = None
    seeds: int = 1
    validation: ValidationRecord | None = None

    def seed_params(self, index: int) -> dict[str, Any]:
        """Seed `index`'s parameters by node."""
        if self.all_params is None:
            if index != 0:
                raise ExperimentError(f"seed {index} of a one-seed run")
            return self.params
        return take_seed(self.all_params, index)


def curves_of(history: Mapping[str, np.ndarray]) -> dict[str, dict[str, list[float]]]:
    """Figure 43: each node's mean episode return per update against world ticks."""
    steps = history.get("env_steps")
    out = {}
    for name in NODES:
        ret = history.get(f"tree/{name}/episode_return")
        if ret is None or steps is None:
            continue
        ok = np.isfinite(ret)
        out[name] = {"env_steps": steps[ok].tolist(), "episode_return": ret[ok].tolist()}
    return out


def seeds_curves(histories: SequenceT[Mapping[str, np.ndarray]]) -> dict[str, dict[str, Any]]:
    """`curves_of` each seed's history, merged per node (`report.merge_curves`: the mean over
    seeds, and "per_seed")."""
    per_seed = [curves_of(h) for h in histories]
    out = {}
    for name in NODES:
        mine = [{"env_steps": c[name]["env_steps"], "mission_return": c[name]["episode_return"]}
                for c in per_seed if name in c]
        merged = merge_curves(mine)
        if merged:
            merged["episode_return"] = merged.pop("mission_return")
            out[name] = merged
    return out


def train(budget: str | Budget, key: jax.Array, log_dir: str | Path | None = None,
          progress: bool = True, validation: Validation | None = None) -> Trained:
    """Train both nodes of the learned tree at once (walls and roof, random layouts). `key` is
    one key or stacked seed keys (`exp1.experiment_keys`): the seeds train together. With
    `validation` (`house_validation`) each seed keeps its best-validated parameters."""
    setup = learning_setup(budget)
    start = time.perf_counter()
    result = train_seeds(setup, as_seed_keys(key), log_dir=log_dir, progress=progress,
                         validation=validation)
    jax.block_until_ready(result.params)
    return Trained(result.trainer, result.seed_params(0), seeds_curves(result.histories),
                   int(result.state.env_steps[0]), time.perf_counter() - start,
                   result.params, result.seeds, result.validation)


VALIDATION_HOUSE = "roof"
"""The house `house_validation` plays: it holds the walls, so a seed that finishes it has built
both, and it is the harder of the two targets."""

VALIDATION_TEMPERATURE = {MOVEMENT: 4.0, TARGETING: 8.0}
"""The per-node temperatures `house_validation` plays at, from the middle of
`NODE_TEMPERATURES` (the table's temperature is chosen afterwards, on the picked parameters)."""


def house_score(built: np.ndarray, steps: np.ndarray, max_steps: int) -> float:
    """A validation score that ranks by missions finished, then by fewer steps per mission (an
    unfinished one counted at `max_steps`): the steps term stays under one mission's worth."""
    built = np.asarray(built, bool)
    censored = float(np.mean(np.where(built, steps, max_steps))) / max_steps
    return float(np.mean(built)) - censored / (len(built) + 1)


def learned_evaluator(trainer: TreeTrainer, house: str, missions: int,
                      max_steps: int) -> Evaluator:
    """The Learned tree's evaluator over `missions` missions of `house`, with `phase_tally`'s
    tallies: the table's program, so validation and the table can share one compile."""
    env = worlds(house)
    tree, _ = tree_for("Learned", None, env, policies=trainer.tree.policies)
    return make_house_evaluator(tree, env, missions, max_steps, phase_tally(tree))


def house_validation(budget: Budget, key: jax.Array, missions: int, max_steps: int,
                     house: str = VALIDATION_HOUSE,
                     temperature: Temperature = VALIDATION_TEMPERATURE,
                     evaluator: Callable[[TreeTrainer], Evaluator] | None = None
                     ) -> Validation | None:
    """Validation during the house's training (`train.nodes.validation`): each seed's learned
    tree plays `missions` missions of `house` drawn from `key` (the validation missions, never
    the table's), acting as `budget.eval_mode` says at `temperature`, scored by `house_score`;
    None when the budget validates nothing (`Budget.validation_episodes` 0). `evaluator(trainer)`
    gives the compiled evaluation to play (default `learned_evaluator`: `run_experiment` passes
    the one its table plays)."""
    if not budget.validation_episodes:
        return None
    if house not in HOUSES:
        raise ExperimentError(f"house must be one of {HOUSES}, got {house!r}")
    check_temperature(temperature, "validation temperature")

    def make_score(trainer: TreeTrainer) -> Callable[[Any], np.ndarray]:
        run = (evaluator(trainer) if evaluator is not None
               else learned_evaluator(trainer, house, missions, max_steps))

        def score(params: Mapping[str, Any]) -> np.ndarray:
            seeds = int(jax.tree.leaves(params)[0].shape[0])
            out = []
            for i in range(seeds):
                tick = evaluation_params(trainer, take_seed(params, i), budget.eval_mode,
                                         temperature)
                built, steps, *_ = jax.device_get(run(tick, key))
                out.append(house_score(built, steps, max_steps))
            return np.asarray(out)
        return score

    return Validation(make_score, budget.validation_schedule())



def policy_file(out: str | Path, node: str, seed: int = 0) -> Path:
    """Where `run_experiment` saves seed `seed`'s policy of learning node `node`."""
    return seed_path(Path(out) / "checkpoints" / f"{node.lower()}.jbt", seed)


def save_policies(out: str | Path, trained: Trained) -> list[Path]:
    """Every seed's policy of both nodes under `out/checkpoints` (`policy_file`)."""
    paths = []
    for i in range(trained.seeds):
        params = trained.seed_params(i)
        for name in NODES:
            paths.append(Path(export_policy(policy_file(out, name, i), trained.trainer, name,
                                            params[name], experiment="exp4", seed=i)))
    return paths


def load_trained(out: str | Path, budget: str | Budget, seeds: int = 1) -> Trained:
    """The learned tree of a `run_experiment` folder from its saved policies (`save_policies`),
    to evaluate again (`run_experiment(..., trained=...)`) without training; `budget` is the
    one it trained at (the nodes' networks)."""
    trainer = make_tree_trainer(learning_setup(budget))
    missing = [str(policy_file(out, n, i)) for i in range(seeds) for n in NODES
               if not policy_file(out, n, i).exists()]
    if missing:
        raise ExperimentError(f"{out}: no saved policy {missing[0]} (run_experiment saves "
                              f"them under checkpoints/)")
    per_seed = [{n: import_policy(policy_file(out, n, i), trainer, n) for n in NODES}
                for i in range(seeds)]
    table = Path(out) / "table.json"
    steps = json.loads(table.read_text())["meta"].get("training_steps", 0) if table.exists() else 0
    return Trained(trainer, per_seed[0], {}, int(steps), 0.0, stack_seeds(per_seed), seeds)


def train_keys(seed: int = 0, seeds: int = 1) -> jax.Array:
    """The stacked training keys of `run_experiment`'s seeds `seed..seed+seeds-1`."""
    return split_keys(experiment_keys(seed, seeds), 2)[:, 0]


def eval_key(seed: int = 0) -> jax.Array:
    """The key of `run_experiment(seed=seed)`'s table missions (any number of seeds)."""
    return split_keys(experiment_keys(seed, 1), 2)[0, 1]


def validation_key(seed: int = 0) -> jax.Array:
    """The key of `run_experiment(seed=seed)`'s validation missions (`house_validation` during
    training, then `choose_temperature`): drawn beside the table's, never the same."""
    return jax.random.fold_in(eval_key(seed), VALIDATION_STREAM)


def tree_for(configuration: str, trained: Trained | None, env: SimWorlds,
             mode: str = "predict", seed: int = 0,
             temperature: Temperature = EVAL_TEMPERATURE,
             policies: Mapping[str, Any] | None = None) -> tuple[CompiledTree, Any]:
    """The compiled tree and tick parameters of a configuration (Learned's seed `seed`, acting
    as `mode` says: `Budget.eval_mode`, DQN at `temperature`). Given the nodes' `policies`
    (a trainer's, while it trains) Learned's tree is compiled without `trained`, and its
    parameters are None."""
    if configuration == "Manual":
        return compile_house(manual_tree(), env), {}
    if policies is not None:
        return compile_house(learned_tree(), env, dict(policies)), None
    if trained is None:
        raise ExperimentError("the Learned configuration needs a trained tree")
    policies = dict(trained.trainer.tree.policies)
    return compile_house(learned_tree(), env, policies), learned_params(trained, seed, mode,
                                                                          temperature)


def learned_params(trained: Trained, seed: int = 0, mode: str = "predict",
                   temperature: Temperature = EVAL_TEMPERATURE) -> dict[str, Any]:
    """Learned's tick parameters for seed `seed`, acting as `mode` says at `temperature`
    (`tree_for` without compiling the tree again)."""
    return evaluation_params(trained.trainer, trained.seed_params(seed), mode, temperature)


def temperature_grid(per_node: Mapping[str, SequenceT[float]] = NODE_TEMPERATURES
                     ) -> tuple[dict[str, float], ...]:
    """Every combination of the nodes' candidate temperatures, as per-node mappings."""
    names = list(per_node)
    return tuple(dict(zip(names, combo, strict=True))
                 for combo in itertools.product(*(per_node[n] for n in names)))


OBJECTIVES = ("finished", "censored_steps")


def choose_temperature(run: Evaluator, params_at: Callable[[int, Temperature], Any], seeds: int,
                       key: jax.Array, max_steps: int,
                       candidates: SequenceT[Temperature] = EVAL_TEMPERATURES,
                       objective: str = "finished") -> tuple[Temperature, list[dict[str, Any]]]:
    """The evaluation temperature of a learned tree: each candidate (one temperature, or one
    per node) plays every seed (`params_at(seed, temperature)`: its tick parameters) through
    `run`, the tree's `make_house_evaluator` (the table's, so the two share one compile), on
    the validation missions of `key` (not the table's), censored at `max_steps`;
    `best_temperature` picks by `objective`. Returns it and one summary per candidate."""
    if objective not in OBJECTIVES:
        raise ExperimentError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if not candidates:
        raise ExperimentError("temperatures: no candidates")
    for t in candidates:
        check_temperature(t, f"temperatures {tuple(candidates)!r}: each")
    tried = []
    for t in candidates:
        t = dict(t) if isinstance(t, Mapping) else float(t)
        finished, steps, censored = [], [], []
        for i in range(seeds):
            built, taken, *_ = jax.device_get(run(params_at(i, t), key))
            built = np.asarray(built, bool)
            finished.append(float(np.mean(built)))
            steps.append(float(np.mean(taken)))
            censored.append(float(np.mean(np.where(built, taken, max_steps))))
        tried.append({"temperature": t, "finished": float(np.mean(finished)),
                      "steps": float(np.mean(steps)), "censored_steps": float(np.mean(censored)),
                      "per_seed_finished": finished})
    return best_temperature(tried, objective), tried


def best_temperature(tried: SequenceT[Mapping[str, Any]], objective: str = "finished"
                     ) -> Temperature:
    """`choose_temperature`'s rule over its summaries. "finished": the most finished, then the
    fewest steps; "censored_steps": the fewest steps per mission with an unfinished one counted
    at the limit (the expected time to build), then the most finished; then the lowest
    temperature (per node in the candidates' order)."""
    def lowest(t):
        return tuple(t.values()) if isinstance(t, Mapping) else (t,)

    if objective == "finished":
        def rank(r):
            return (-r["finished"], r["steps"], lowest(r["temperature"]))
    elif objective == "censored_steps":
        def rank(r):
            return (r["censored_steps"], -r["finished"], lowest(r["temperature"]))
    else:
        raise ExperimentError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    return min(tried, key=rank)["temperature"]


def temperature_text(t: Temperature | None) -> str:
    """"T=4" or "Movement T=2, Targeting T=8"."""
    if t is None:
        return "-"
    if isinstance(t, Mapping):
        return ", ".join(f"{name} T={float(v):g}" for name, v in t.items())
    return f"T={float(t):g}"


def table_markdown(rows: list[dict[str, Any]]) -> str:
    """Table 8's layout with the finished fraction, blocks placed and deaths (over every
    seed's missions)."""
    def f(x):
        return "-" if x is None else f"{x:.1f}"
    lines = ["| Configuration | House | Missions | Finished | Steps max | Steps min | Steps mean "
             "| Blocks placed mean | Deaths |", "|" + "---|" * 9]
    for r in rows:
        s, b = r["steps"], r["blocks_placed"]
        missions = r["missions"] * r.get("seeds", 1)
        lines.append(f"| {r['configuration']} | {r['house']} | {missions} | "
                     f"{r['finished']:.2f} | {f(s['max'])} | {f(s['min'])} | {f(s['mean'])} | "
                     f"{f(b['mean'])} | {r['deaths']} |")
    return "\n".join(lines) + "\n"


def seeds_markdown(rows: SequenceT[Mapping[str, Any]]) -> str:
    """Per row: seeds, finished fraction, steps per mission (unfinished: the limit) and steps
    of finished missions with their 95% intervals, and per seed the finished fraction and the
    mean steps of its finished missions."""
    rows = [r for r in rows if "interval" in r]
    if not rows:
        return ""
    lines = ["", f"**Over seeds** ({METHOD}, {int(LEVEL * 100)}% intervals)", "",
             "| Configuration | House | Seeds | Finished [95% CI] | Steps per mission [95% CI] "
             "| Steps of finished missions [95% CI] | Finished per seed "
             "| Steps of finished missions per seed |", "|" + "---|" * 8]
    for r in rows:
        iv, ps = r["interval"], r["per_seed"]
        done = Interval(**iv["finished_steps"]).text(0) if "finished_steps" in iv else "-"
        lines.append(
            f"| {r['configuration']} | {r['house']} | {r['seeds']} | "
            f"{Interval(**iv['finished']).text(2)} | {Interval(**iv['steps']).text(0)} | "
            f"{done} | "
            + ", ".join(f"{x:.2f}" for x in ps["finished"]) + " | "
            + ", ".join("-" if x is None else f"{x:.0f}" for x in ps["finished_steps"]) + " |")
    return "\n".join(lines) + "\n"


def phases_markdown(rows: SequenceT[Mapping[str, Any]]) -> str:
    """Per row with `phase_ticks`: the mean ticks of a finished mission in each phase and the
    rest (crafting, selecting, placing)."""
    rows = [r for r in rows if r.get("phase_ticks") and r["steps"]["mean"] is not None]
    if not rows:
        return ""
    lines = ["", "**Ticks of a finished mission by phase** (mean)", "",
             "| Configuration | House | " + " | ".join(PHASES) + " | rest | all |",
             "|" + "---|" * (len(PHASES) + 4)]
    for r in rows:
        ph = r["phase_ticks"]
        rest = r["steps"]["mean"] - sum(ph[p] for p in PHASES)
        lines.append(f"| {r['configuration']} | {r['house']} | "
                     + " | ".join(f"{ph[p]:.0f}" for p in PHASES)
                     + f" | {rest:.0f} | {r['steps']['mean']:.0f} |")
    return "\n".join(lines) + "\n"


def write_results(out: Path, rows: list[dict[str, Any]], meta: Mapping[str, Any],
                  curves: Mapping[str, Any] | None = None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    conclusions = exp4_conclusions(rows)
    note = f"Made by `{meta['command']}`.\n\n" if meta.get("command") else ""
    picked = ([{"configuration": f"Learned ({meta['validation']['house']}, "
                                 f"{temperature_text(meta['validation']['temperature'])})",
                "validation": meta["validation"]}] if meta.get("validation") else [])
    (out / "table.md").write_text(note + "**Experiment 4 (Table 8)**\n\n" + table_markdown(rows)
                                  + seeds_markdown(rows) + phases_markdown(rows)
                                  + validation_markdown(picked, digits=3)
                                  + conclusions_markdown(conclusions))
    (out / "table.json").write_text(json.dumps({"meta": dict(meta), "rows": rows,
                                                "conclusions": conclusions}, indent=1))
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
                   command: str | None = None, max_steps: int | None = None, seeds: int = 1,
                   houses: SequenceT[str] = HOUSES, temperature: Temperature | None = None,
                   trained: Trained | None = None) -> list[dict[str, Any]]:
    """Train the learned tree (`seeds` seeds, `seed`, `seed + 1`, ..., together, on
    `train_keys`, validated as the budget says by `house_validation` on the validation
    missions; or take `trained`, made by `train` on them), evaluate Manual (once) and each
    seed of Learned on the same missions of each house in `houses` (capped at `max_steps`,
    default `EVAL_STEPS` of a named budget), write the folder. In "predict" mode Learned acts
    at `temperature` (one, or one per node), or when None, in each house, at the per-node
    temperatures (`temperature_grid`) that are best by `HOUSE_OBJECTIVES` on validation
    missions of that house (`choose_temperature`): the roof's inner blocks are aimed at from
    below, a different task for Targeting."""
    unknown = [h for h in houses if h not in HOUSES]
    if unknown or not houses:
        raise ExperimentError(f"houses must be some of {HOUSES}, got {tuple(houses)!r}")
    if max_steps is None:
        max_steps = EVAL_STEPS.get(budget if isinstance(budget, str) else "full", 30_000)
    budget = house_budget(budget)
    out = Path(out_dir)
    if temperature is not None:
        check_temperature(temperature, "temperature")
    meta = {"experiment": "exp4", "scenario": "house_building", "budget": budget.__dict__,
            "seed": seed, "seeds": seeds, "eval_max_steps": max_steps, "command": command}
    if trained is not None and trained.seeds != seeds:
        raise ExperimentError(f"trained has {trained.seeds} seed(s), seeds={seeds}")
    k_eval, k_validate = eval_key(seed), validation_key(seed)
    evaluators: dict[tuple[str, str], Evaluator] = {}

    def evaluator(name: str, house: str, trainer: TreeTrainer | None = None) -> Evaluator:
        # one compiled evaluation per tree and house, shared by the validations and the table;
        # Learned's is built from `trainer` while it trains, else from the trained tree
        if (name, house) not in evaluators:
            if name == "Manual":
                env = worlds(house)
                tree, _ = tree_for(name, None, env)
                evaluators[name, house] = make_house_evaluator(tree, env, missions,
                                                               int(max_steps), phase_tally(tree))
            else:
                evaluators[name, house] = learned_evaluator(trainer or trained.trainer, house,
                                                            missions, int(max_steps))
        return evaluators[name, house]

    if trained is None:
        validating = house_validation(
            budget, k_validate, missions, int(max_steps),
            evaluator=lambda trainer: evaluator("Learned", VALIDATION_HOUSE, trainer))
        trained = train(budget, train_keys(seed, seeds), out / "logs", progress, validating)
        save_policies(out, trained)
    meta["training_steps"] = trained.steps
    meta["train_seconds"] = round(trained.seconds, 1)
    if trained.validation is not None:
        meta["validation"] = {**validation_json(trained.validation, budget,
                                                trained.trainer.config.steps_per_update),
                              "missions": missions, "house": VALIDATION_HOUSE,
                              "temperature": VALIDATION_TEMPERATURE}

    temperatures: dict[str, Temperature] = {}
    if budget.eval_mode == "predict":
        validation = {}
        for house in houses:
            chosen = temperature
            if chosen is None:
                run = evaluator("Learned", house)
                chosen, tried = choose_temperature(
                    run, lambda i, t: learned_params(trained, i, "predict", t),
                    trained.seeds, k_validate, max_steps, temperature_grid(),
                    HOUSE_OBJECTIVES[house])
                validation[house] = {"missions": missions, "objective": HOUSE_OBJECTIVES[house],
                                     "tried": tried}
                print(f"validation ({house}): " + "; ".join(
                    f"{temperature_text(r['temperature'])} finished {r['finished']:.2f}, "
                    f"{r['censored_steps']:.0f} steps" for r in tried)
                      + f" -> {temperature_text(chosen)}", flush=True)
            temperatures[house] = (dict(chosen) if isinstance(chosen, Mapping)
                                   else float(chosen))
        if validation:
            meta["temperature_validation"] = validation
        meta["eval_temperature"] = temperatures
    rows = []
    for house in houses:
        for name in CONFIGURATIONS:
            run = evaluator(name, house)
            if name == "Manual":
                tick = [{}]
            else:
                at = temperatures.get(house, EVAL_TEMPERATURE)
                tick = [learned_params(trained, i, budget.eval_mode, at)
                        for i in range(trained.seeds)]
            rows.append(house_row(name, house, play_each(run, tick, k_eval)))
            evaluators.pop((name, house))
            write_results(out, rows, meta, trained.curves)
            r = rows[-1]
            print(f"{name:>8} {house:>5}: finished {r['finished']:.2f} (per seed "
                  f"{r['per_seed']['finished']})  steps {r['steps']['mean']}  blocks "
                  f"{r['blocks_placed']['mean']:.1f}  deaths {r['deaths']}", flush=True)
    return rows


__all__ = [
    "CONFIGURATIONS", "EVAL_STEPS", "VALIDATION_HOUSE", "VALIDATION_TEMPERATURE",
    "house_score", "house_validation", "learned_evaluator", "NODES", "load_trained", "policy_file",
    "save_policies", "EVAL_TEMPERATURE", "EVAL_TEMPERATURES", "HOUSE_OBJECTIVES",
    "NODE_TEMPERATURES",
    "OBJECTIVES", "PHASES", "Temperature", "phase_tally", "phase_ticks", "phases_markdown",
    "best_temperature", "choose_temperature", "eval_key", "validation_key",
    "temperature_grid", "temperature_text", "evaluate_each", "exp4_conclusions",
    "house_row", "pool", "row_name", "seeds_curves", "seeds_markdown", "HOUSES", "MISSIONS",
    "MOVEMENT", "TARGETING", "HouseEval",
    "Trained", "compile_house", "curves_of", "evaluate", "gather", "house_budget", "house_dqn",
    "learned_tree",
    "learned_params", "learning_setup", "on_marker", "make_house_evaluator", "manual_tree",
    "movement_node",
    "place", "plan", "play_each", "plot_steps", "run_experiment", "table_markdown",
    "targeting_node", "train",
    "train_keys",
    "tree_for", "worlds", "write_results", "TRAIN_WORLDS",
]

"""Experiment 1 (Section 4, Table 3): its trees, configurations and runner.

    rows = run_experiment("exp1", "results/exp1", budget="quick")

- `figure13()`, `manual_tree()`: Figure 13, the hand-designed fighting tree (as in trees.md, and
  aiming first, the order that fights);
- `learning_tree(observation, actions)`: Figure 15, `->[ (enemy close?), *Fight ]`, with one of
  Table 3's observation and action sets (`train.thesis.spaces`);
- `EXP1`: Table 3's rows; `dqn_algorithm`, `ppo_algorithm`: how their nodes learn.

trains every learned configuration of Table 3 through its tree (`train.nodes.trainer`), evaluates
every configuration (learned, Manual, Random) over 50 missions with Table 2's reward applied
after each tick (`train.nodes.evaluate`), and writes the results folder:

- `table.md`, `table.json` (one row per configuration: reward, health and steps, each
  {"max", "min", "mean"}, and the number of training steps), `episodes.json` (per mission);
- `learning_curves.png` (Figure 16), `box_reward.png`, `box_health.png`, `box_steps.png`
  (Figures 17-19);
- `checkpoints/<configuration>.jbt` (each learned node's parameters) and `logs/<configuration>/`
  (training metrics as CSV and TensorBoard).

With `seeds=N` every learned row trains N seeds at once (`train.nodes.seeds`: seed `seed + i`
is the run `seed=seed + i` alone would train), evaluated on the same missions (the first seed's
evaluation key); rows report the mean over seeds with a 95% interval (`train.thesis.stats`), and
table.json/table.md end with the thesis's conclusions judged on them
(`train.thesis.conclusions`). Seed i's policy is `checkpoints/<configuration>.seed<i>.jbt`
(seed 0 keeps the one-seed name); the metrics CSV has every seed's columns.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable, Mapping
from collections.abc import Sequence as SequenceT
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import numpy as np

from jaxbt import Fallback, LearningAction, Node, Sequence
from train.algos.dqn import DQNConfig
from train.algos.ppo import PPOConfig
from train.envs.worlds import SimWorlds
from train.io.checkpoint import read_checkpoint_info, save_params
from train.nodes.evaluate import EvalResult, Evaluate, evaluate_tree, shared_evaluators
from train.nodes.learners import NodeLearner
from train.nodes.seeds import (
    evaluate_seeds,
    pool_evaluations,
    seed_keys,
    seed_path,
    split_keys,
    take_seed,
    train_seeds,
)
from train.nodes.trainer import (
    TreeLearningSetup,
    TreeTrainer,
    load_node_params,
    make_tree_trainer,
    node_meta,
)
from train.nodes.validation import Retry, Validation, ValidationRecord
from train.thesis import report
from train.thesis.arenas import EXP1_OVERRIDES, exp1_worlds
from train.thesis.budgets import EVAL_MODES, Budget, ExperimentError, budget_of
from train.thesis.leaves import (
    IN_RANGE,
    SAFE_DISTANCE,
    compile_fight_tree,
    fight_actions,
    fight_conditions,
)
from train.thesis.rewards import fight_reward
from train.thesis.spaces import ACTION_SET_NAMES, OBSERVATION_NAMES, actions, observation

KINDS = ("dqn", "ppo", "manual", "random")

FIGHT_NODE = "Fight"
"""The name of Figure 15's learning node (its key in policies and parameters)."""


# ---------------------------------------------------------------- trees


def figure13(reach: float = IN_RANGE, safe: float = SAFE_DISTANCE) -> Node:
    """Figure 13 as trees.md draws it: approach, back off, stop, aim, strafe, attack."""
    c, a = fight_conditions(reach, safe), fight_actions()
    return Sequence([
        c["enemy close?"],
        Fallback([c["enemy in range?"], a["move forward"]]),
        Fallback([c["safe distance?"], a["move backward"]]),
        a["stop move"],
        Fallback([c["enemy targeted?"], a["target enemy"]]),
        a["move left"],
        a["start attack"],
    ], name="fight")


def manual_tree(aim_first: bool = True) -> Node:
    """Figure 13: aim, approach into range, back off when too close, stop, strafe left, attack.

    trees.md puts `?[ (enemy targeted?), target enemy ]` after the moves (`aim_first=False`,
    `figure13`). In the simulator that order never aims while approaching, because `move
    forward` returns RUNNING and the reactive Sequence stops there: the agent walks off along
    its first heading while the skeleton side-steps, and loses every mission. Aiming first is
    the order that fights as the thesis describes.
    """
    if not aim_first:
        return figure13()
    c, a = fight_conditions(), fight_actions()
    return Sequence([
        c["enemy close?"],
        Fallback([c["enemy targeted?"], a["target enemy"]]),
        Fallback([c["enemy in range?"], a["move forward"]]),
        Fallback([c["safe distance?"], a["move backward"]]),
        a["stop move"],
        a["move left"],
        a["start attack"],
    ], name="fight")


def learning_tree(observation_set: str = "5 obs", action_set: str = "9 actions") -> Node:
    """Figure 15: `->[ (enemy close?), *Fight ]` with the named observation and action sets."""
    node = LearningAction(FIGHT_NODE, actions(action_set), observation(observation_set))
    return Sequence([fight_conditions()["enemy close?"], node], name="learning fight")


# ---------------------------------------------------------------- configurations


@dataclass(frozen=True)
class Configuration:
    """One row of Table 3: how the Fight node chooses (dqn, ppo, random) or the manual tree,
    with the node's observation and action sets (`train.thesis.spaces`)."""

    name: str
    kind: str
    observation: str = "5 obs"
    actions: str = "9 actions"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ExperimentError(f"configuration {self.name!r}: kind must be one of {KINDS}, "
                                  f"got {self.kind!r}")
        if self.observation not in OBSERVATION_NAMES:
            raise ExperimentError(f"configuration {self.name!r}: unknown observation "
                                  f"{self.observation!r}; known: {OBSERVATION_NAMES}")
        if self.actions not in ACTION_SET_NAMES:
            raise ExperimentError(f"configuration {self.name!r}: unknown action set "
                                  f"{self.actions!r}; known: {ACTION_SET_NAMES}")
        if self.kind == "dqn" and self.actions == "multi":
            raise ExperimentError(f"configuration {self.name!r}: DQN takes a Discrete action "
                                  "set here (the thesis trained 'multi' with PPO only)")

    @property
    def learned(self) -> bool:
        return self.kind in ("dqn", "ppo")

    @property
    def slug(self) -> str:
        """A file-name form of the name: 'DQN 5 obs' -> 'dqn_5_obs'."""
        return re.sub(r"[^a-z0-9]+", "_", self.name.lower()).strip("_")

    def tree(self):
        """The tree description: Figure 13 for Manual, else Figure 15 with this node."""
        if self.kind == "manual":
            return manual_tree()
        return learning_tree(self.observation, self.actions)


EXP1: tuple[Configuration, ...] = (
    Configuration("DQN", "dqn", "3 obs"),
    Configuration("DQN 5 obs", "dqn", "5 obs"),
    Configuration("DQN continuous", "dqn", "continuous"),
    Configuration("DQN 4 obs continuous", "dqn", "4 obs continuous"),
    Configuration("DQN 8 move", "dqn", "5 obs", "8 move"),
    Configuration("DQN 8 move stop", "dqn", "5 obs", "8 move stop"),
    Configuration("PPO", "ppo", "3 obs"),
    Configuration("PPO 5 obs", "ppo", "5 obs"),
    Configuration("PPO continuous", "ppo", "continuous"),
    Configuration("PPO 4 obs continuous", "ppo", "4 obs continuous"),
    Configuration("PPO multi", "ppo", "5 obs", "multi"),
    Configuration("Manual", "manual"),
    Configuration("Random", "random", "5 obs"),
    Configuration("Random multi", "random", "5 obs", "multi"),
)
"""Table 3's rows, in the thesis's order."""

EXPERIMENTS: dict[str, tuple[Configuration, ...]] = {"exp1": EXP1}

THESIS_MEAN_REWARD: dict[str, float] = {
    "DQN": 1506.12, "DQN 5 obs": 1809.46, "DQN continuous": 980.88,
    "DQN 4 obs continuous": 2145.75, "DQN 8 move": -94.16, "DQN 8 move stop": 1859.6,
    "PPO": 1555.62, "PPO 5 obs": 1713.95, "PPO continuous": 689.50,
    "PPO 4 obs continuous": 1639.80, "PPO multi": 1716.9, "Manual": 1651.56, "Random": -774.9,
    "Random multi": 1620.33,
}
"""Table 3's mean rewards (thesis, 50 evaluation missions in Malmö), for comparison."""


def configuration(name: str, experiment: str = "exp1") -> Configuration:
    """One configuration of an experiment by its Table 3 name (case-insensitive; '_' = ' ')."""
    configs = experiment_configurations(experiment)
    wanted = name.lower().replace("_", " ").strip()
    for c in configs:
        if c.name.lower() == wanted:
            return c
    raise ExperimentError(f"{experiment}: unknown configuration {name!r}; known: "
                          f"{[c.name for c in configs]}")


def experiment_configurations(experiment: str) -> tuple[Configuration, ...]:
    if experiment not in EXPERIMENTS:
        raise ExperimentError(f"unknown experiment {experiment!r}; known: {sorted(EXPERIMENTS)}")
    return EXPERIMENTS[experiment]


# ---------------------------------------------------------------- how the nodes learn


DQN_REWARD_SCALE = 0.01
"""DQN nodes learn from Table 2's reward times this (kill/death +-1000 -> +-10, a damage point
10 -> 0.1), so TD errors sit around the Huber loss's knee (1) instead of in its linear tail."""

DQN_REPLAY_RATIO = 16
"""Sampled transitions per collected one: `gradient_steps * batch_size = ratio * chunk` (SB2's
DQN, the thesis's, samples a batch every tick). Many worlds collect a chunk far faster than one
world did, so fewer samples per transition leave too few gradient steps in a run: at a low ratio
the DQN 5 obs and DQN continuous rows lost every mission on some seeds that this ratio wins
(the runs are in the benchmark report)."""


def replay_gradient_steps(replay_ratio: float, chunk: int, batch_size: int) -> int:
    """Gradient steps per rollout chunk of `chunk` ticks so that `steps * batch_size` samples
    `replay_ratio` transitions per collected one (at least 4)."""
    return max(4, int(replay_ratio * chunk) // batch_size)


def dqn_algorithm(budget: Budget) -> DQNConfig:
    """DQN for many worlds: the thesis's 64-64 MLP, a larger replay and batch, gradient steps
    per rollout chunk growing with the chunk (`DQN_REPLAY_RATIO`), exploration decayed over the
    first 20% of the run and the learning rate annealed to 0, so the final policy settles."""
    chunk = budget.num_worlds * budget.dqn_rollout_steps
    batch = 256
    return DQNConfig(
        buffer_size=max(200_000, chunk), batch_size=batch, learning_rate=5e-4, anneal_lr=True,
        gamma=0.99, learning_starts=min(10_000, max(budget.total_steps // 10, 1)),
        gradient_steps=replay_gradient_steps(DQN_REPLAY_RATIO, chunk, batch),
        target_update_interval=max(10 * chunk, 1000), exploration_fraction=0.2,
        exploration_final_eps=0.02, double_q=True, dueling=True, widths=(64, 64),
        total_timesteps=budget.total_steps, num_envs=budget.num_worlds,
        train_freq=budget.dqn_rollout_steps, updates_per_call=1,
    )


FAST_DQN_REWARD_SCALE = 1.0
"""`dqn_fast_algorithm`'s nodes learn from Table 2's reward unscaled, as SB3's DQN does."""


def dqn_fast_algorithm(budget: Budget) -> DQNConfig:
    """`dqn_algorithm` tuned to beat Manual soonest in wall time (the train_tree benchmark),
    after SB3's recipe: a plain DQN (no dueling, no double Q) on the unscaled reward
    (`FAST_DQN_REWARD_SCALE`), where the Huber loss counts the +-1000 events' TD errors by their
    sign, so they do not swamp the damage terms; a constant learning rate of 1e-3, batches of
    512 at replay ratio 2, learning from the first chunk, the target copied every chunk,
    exploration over the run's first 5%. It beat Manual within a few chunks and stayed above
    it, where Experiment 1's settings (scaled reward, dueling double DQN) swung between winning
    and losing every mission from one chunk to the next (the benchmark report, `train_tree`)."""
    chunk = budget.num_worlds * budget.dqn_rollout_steps
    batch = 512
    return dqn_algorithm(budget).replace(
        batch_size=batch, learning_rate=1e-3, anneal_lr=False, learning_starts=chunk,
        gradient_steps=replay_gradient_steps(2, chunk, batch), target_update_interval=chunk,
        exploration_fraction=0.05, exploration_final_eps=0.05, double_q=False, dueling=False)


PPO_ENTROPY_BONUS: dict[str, tuple[float, float | None]] = {"multi": (0.2, 0.01)}
"""The PPO node's entropy bonus per action set where it is not the thesis's constant 0.01:
(start, end), annealed linearly over the run. With the constant, PPO multi's seeds stalled at
a near-uniform policy that never kills far more often; on the single-head rows the annealed
bonus lowered the reward (docs/results.md, "Session 20")."""


def ppo_algorithm(budget: Budget, actions: str = "9 actions") -> PPOConfig:
    """PPO for many worlds: the thesis's 64-64 MLP (tanh), 4 epochs of 4 minibatches per
    rollout chunk, the entropy bonus 0.01 or the action set's `PPO_ENTROPY_BONUS`."""
    start, end = PPO_ENTROPY_BONUS.get(actions, (0.01, None))
    return PPOConfig(
        num_minibatches=4, update_epochs=4, learning_rate=3e-4, anneal_lr=True, gamma=0.99,
        gae_lambda=0.95, clip_eps=0.2, ent_coef=start, ent_coef_final=end, widths=(64, 64),
        activation="tanh",
        total_timesteps=budget.total_steps, num_envs=budget.num_worlds,
        n_steps=budget.ppo_rollout_steps,
    )


DQN_SETTINGS = ("exp1", "fast")
"""`learning_setup`'s DQN settings: Experiment 1's (`dqn_algorithm`) or the wall-time-fast
ones of the train_tree benchmark (`dqn_fast_algorithm`)."""


def learning_setup(config: Configuration, budget: str | Budget,
                   worlds: SimWorlds | None = None, dqn_settings: str = "exp1"
                   ) -> TreeLearningSetup:
    """The tree, worlds and Fight node's learner of a learned configuration."""
    if not config.learned:
        raise ExperimentError(f"configuration {config.name!r} ({config.kind}) is not trained")
    if dqn_settings not in DQN_SETTINGS:
        raise ExperimentError(f"dqn_settings must be one of {DQN_SETTINGS}, got "
                              f"{dqn_settings!r}")
    budget = budget_of(budget)
    fast = dqn_settings == "fast"
    if config.kind == "dqn":
        algorithm = dqn_fast_algorithm(budget) if fast else dqn_algorithm(budget)
        scale = FAST_DQN_REWARD_SCALE if fast else DQN_REWARD_SCALE
    else:
        algorithm, scale = ppo_algorithm(budget, config.actions), 1.0
    return TreeLearningSetup(
        tree=config.tree(), env=worlds or exp1_worlds(),
        learners={FIGHT_NODE: NodeLearner(algorithm, reward=fight_reward,
                                             reward_scale=scale)},
        config=budget.tree_config(config.kind), mission_reward=fight_reward)


# ---------------------------------------------------------------- running


@dataclass
class ConfigurationResult:
    """One configuration's outcome: evaluation, training steps and time, curve, parameters.
    `evaluation` pools the `seeds` seeds' missions (seed-major); `params` is the first seed's
    (what a one-seed run returns), `all_params` every seed's with a leading seed axis."""

    config: Configuration
    evaluation: EvalResult
    training_steps: int = 0
    train_seconds: float = 0.0
    curve: dict[str, Any] = field(default_factory=dict)
    params: Any = None
    trainer: TreeTrainer | None = None
    seeds: int = 1
    all_params: Any = None
    validation: dict[str, Any] | None = None

    def row(self) -> dict[str, Any]:
        """The table.json row."""
        return report.fight_row(self.config, self.evaluation, self.training_steps,
                                self.train_seconds, self.seeds, self.validation)


def evaluate_fixed(config: Configuration, worlds: SimWorlds, n_episodes: int, key: jax.Array
                   ) -> EvalResult:
    """Evaluate Manual (Figure 13) or Random (Figure 15 with the uniform policy)."""
    if config.learned:
        raise ExperimentError(f"configuration {config.name!r} needs training first")
    tree = compile_fight_tree(config.tree(), worlds.params, worlds.static)
    return evaluate_tree(tree, None, worlds, fight_reward, n_episodes, key)


def mission_curve(history: Mapping[str, np.ndarray]) -> dict[str, list[float]]:
    """Mean mission return per update against world ticks (NaN-free points only)."""
    ret = history.get("tree/mission/episode_return")
    if ret is None:
        ret = history.get(f"tree/{FIGHT_NODE}/episode_return")
    steps = history.get("env_steps")
    if ret is None or steps is None:
        return {}
    ok = np.isfinite(ret)
    return {"env_steps": steps[ok].tolist(), "mission_return": ret[ok].tolist()}


def seeds_curve(histories: SequenceT[Mapping[str, np.ndarray]]) -> dict[str, Any]:
    """`mission_curve` of each seed's history, merged (`report.merge_curves`)."""
    return report.merge_curves([mission_curve(h) for h in histories])


def as_seed_keys(key: jax.Array) -> jax.Array:
    """A row's key as stacked seed keys: one key becomes a seed axis of 1."""
    return key[None] if key.ndim == 0 else key


def train_configuration(config: Configuration, budget: str | Budget, key: jax.Array,
                        worlds: SimWorlds | None = None, out_dir: str | Path | None = None,
                        progress: bool = True) -> ConfigurationResult:
    """Train one learned configuration and evaluate it as `budget.eval_mode` says (its
    eval_episodes missions). `key` is one key or stacked seed keys (`train.nodes.seeds`):
    the seeds train together and are evaluated on the first seed's missions."""
    budget = budget_of(budget)
    worlds = worlds or exp1_worlds()
    setup = learning_setup(config, budget, worlds)
    keys = split_keys(as_seed_keys(key), 2)
    k_train, k_eval = keys[:, 0], keys[0, 1]
    log_dir = None if out_dir is None else Path(out_dir) / "logs" / config.slug
    evaluators = shared_evaluators(setup.env, fight_reward)  # validation's and the table's
    start = time.perf_counter()
    result = train_seeds(setup, k_train, log_dir=log_dir, progress=progress,
                         validation=fight_validation(budget, k_eval, evaluators=evaluators))
    jax.block_until_ready(result.params)
    seconds = time.perf_counter() - start
    evaluations = evaluate_policies(result.trainer, result.params, budget.eval_episodes,
                                    k_eval, budget.eval_mode, evaluators=evaluators)
    if out_dir is not None:
        ckpt = Path(out_dir) / "checkpoints"
        ckpt.mkdir(parents=True, exist_ok=True)
        for i in range(result.seeds):
            save_policy(seed_path(ckpt / f"{config.slug}.jbt", i), config, result.trainer,
                        result.seed_params(i)[FIGHT_NODE], worlds)
    return ConfigurationResult(config, pool_evaluations(evaluations),
                               int(result.state.env_steps[0]), seconds,
                               seeds_curve(result.histories), result.seed_params(0),
                               result.trainer, result.seeds, result.params,
                               validation_json(result.validation, budget,
                                               result.trainer.config.steps_per_update))


STALLED_SCORE = 0.0
"""The validation bar of a fighting row's seed (`Budget.retries`): Table 2's mission reward is
about +1,000 for a kill, -200 for a mission survived without one and -1,250 for a death, so a
mean below 0 is a seed winning fewer than about one mission in five."""

VALIDATION_STREAM = 1
"""Validation missions are drawn from `fold_in(evaluation key, VALIDATION_STREAM)`: never the
test missions, and the training and test keys stay what they are without validation."""


def fight_validation(budget: Budget, eval_key: jax.Array, missions: int | None = None,
                     reset: Any = None,
                     evaluators: Callable[[Any, int], Evaluate] | None = None
                     ) -> Validation | None:
    """The validation of a fighting row (`Budget.validation_episodes` missions, or `missions`,
    reset by `reset`), scored by the mean of Table 2's reward with the nodes acting as in the
    table's evaluation; None when the budget validates nothing. `evaluators`
    (`train.nodes.evaluate.shared_evaluators` of the trainer's env, Table 2's reward and the
    same reset) lets the table play the program validation compiled."""
    if not budget.validation_episodes:
        return None
    n = int(missions or budget.validation_episodes)
    key = jax.random.fold_in(eval_key, VALIDATION_STREAM)

    def make_score(trainer: TreeTrainer) -> Callable[[Any], np.ndarray]:
        get = evaluators or shared_evaluators(trainer.setup.env, fight_reward, reset=reset)
        evaluate = get(trainer.tree, n)

        def score(params: Mapping[str, Any]) -> np.ndarray:
            tick = jax.vmap(lambda p: evaluation_params(trainer, p, budget.eval_mode,
                                                        EXP1_TEMPERATURE))(params)
            seeds = int(jax.tree.leaves(tick)[0].shape[0])
            return np.array([float(np.mean(evaluate(take_seed(tick, i), key)[0]))
                             for i in range(seeds)])
        return score

    retry = Retry(STALLED_SCORE, int(budget.retries)) if budget.retries else None
    return Validation(make_score, budget.validation_schedule(), retry)


def validation_json(record: ValidationRecord | None, budget: Budget, steps_per_update: int
                    ) -> dict[str, Any] | None:
    """A row's validations for table.json: missions, updates (and their world ticks), the
    scores (validations, seeds) and the update each seed's evaluated parameters come from."""
    if record is None:
        return None
    return {"missions": int(budget.validation_episodes),
            "env_steps": (record.updates * int(steps_per_update)).tolist(), **record.to_json()}


def check_temperature(temperature: float | Mapping[str, float],
                      what: str = "evaluation temperature") -> None:
    """Refuse a softmax temperature (one, or one per node) that is not > 0, naming `what`."""
    values = temperature.values() if isinstance(temperature, Mapping) else [temperature]
    if not all(float(v) > 0 for v in values):
        raise ExperimentError(f"{what} must be > 0, got {temperature!r}")


def evaluation_params(trainer: TreeTrainer, params: Mapping[str, Any], mode: str = "predict",
                      temperature: float | Mapping[str, float] | None = None) -> dict[str, Any]:
    """The tick parameters a trained tree is evaluated with (see `Budget.eval_mode`); `mode`
    "predict" softmaxes DQN nodes' Q-values at `temperature` reward units (default
    `PREDICT_TEMPERATURE`), one for every node or a mapping from each DQN node's name to its
    own."""
    per_node = temperature if isinstance(temperature, Mapping) else None
    t = PREDICT_TEMPERATURE if temperature is None or per_node is not None else float(temperature)
    check_temperature(t if temperature is None else temperature)
    if mode == "greedy":
        return trainer.greedy_params(params)
    if mode not in EVAL_MODES:
        raise ExperimentError(f"eval mode must be one of {EVAL_MODES}, got {mode!r}")
    explore, temperatures = {}, {}
    for name, bound in trainer.learners.items():
        if bound.learner.kind == "ppo":
            explore[name] = 1.0
        elif mode == "predict":
            if per_node is not None and name not in per_node:
                raise ExperimentError(f"evaluation temperature: no entry for the DQN node "
                                      f"{name!r} in {dict(per_node)!r}")
            temperatures[name] = t if per_node is None else float(per_node[name])
        else:
            explore[name] = bound.config.exploration_final_eps
    return trainer.act_params(params, explore, temperatures)


PREDICT_TEMPERATURE = 1.0
"""Stable-Baselines 2's DQN `predict(deterministic=False)`: softmax of the raw Q-values."""

EXP1_TEMPERATURE = abs(fight_reward.step)
"""Experiment 1's DQN evaluation temperature, in reward units: one tick's reward (Table 2's
-0.1), so an action worth one tick less than another is e times less likely. At SB2's 1.0 the
"8 move stop" node's one-tick moves, whose Q-values lie within a few reward units, are sampled
nearly alike and it dithers in place; greedy, the 5 obs and continuous nodes lock into a state
they never leave (their observations hide whether attack is held)."""


def evaluate_policy(trainer: TreeTrainer, params: Mapping[str, Any], n_episodes: int,
                    key: jax.Array, mode: str = "predict",
                    temperature: float = EXP1_TEMPERATURE) -> EvalResult:
    """Evaluate an Experiment 1 tree over `n_episodes` missions with Table 2's reward (DQN
    nodes in mode "predict" at `temperature`)."""
    return evaluate_tree(trainer.tree, evaluation_params(trainer, params, mode, temperature),
                         trainer.setup.env, fight_reward, n_episodes, key)


def evaluate_policies(trainer: TreeTrainer, params: Mapping[str, Any], n_episodes: int,
                      key: jax.Array, mode: str = "predict",
                      temperature: float = EXP1_TEMPERATURE,
                      evaluators: Callable[[Any, int], Evaluate] | None = None
                      ) -> list[EvalResult]:
    """`evaluate_policy` of every seed's parameters (`params` with a leading seed axis) on the
    same missions (`train.nodes.seeds.evaluate_seeds`, through `evaluators` when given, as
    `fight_validation` takes them); one result per seed."""
    tick = jax.vmap(lambda p: evaluation_params(trainer, p, mode, temperature))(params)
    run = None if evaluators is None else evaluators(trainer.tree, n_episodes)
    return evaluate_seeds(trainer.tree, tick, trainer.setup.env, fight_reward, n_episodes, key,
                          evaluate=run)


def save_policy(path: str | Path, config: Configuration, trainer: TreeTrainer, params: Any,
                worlds: SimWorlds) -> Path:
    """Save the Fight node's parameters with its spaces, network, configuration name and the
    arena's overrides (what `load_policy` needs to rebuild the tree)."""
    meta = {**node_meta(trainer, FIGHT_NODE), "node": FIGHT_NODE,
            "configuration": config.name, "overrides": dict(worlds.overrides)}
    return save_params(path, params, meta)


def load_policy(path: str | Path, budget: str | Budget = "tiny",
                worlds: SimWorlds | None = None) -> tuple[Configuration, TreeTrainer, Any]:
    """(configuration, trainer, the node's parameters) of a policy saved by `save_policy`.

    The file is untrusted: it names its configuration (which must be one of Table 3's), but
    the arena comes from the caller (`worlds`, default Experiment 1's), never from the file; a
    file whose recorded arena overrides differ from those of `worlds` is refused, naming them.
    """
    meta = read_checkpoint_info(path)["meta"]
    if not isinstance(meta.get("configuration"), str):
        raise ExperimentError(f"{path}: not a policy saved by an experiment (no configuration)")
    config = configuration(meta["configuration"])
    if not config.learned:
        raise ExperimentError(f"{path}: records configuration {config.name!r}, which has no "
                              "learned policy")
    worlds = worlds or exp1_worlds()
    recorded = meta.get("overrides")
    if recorded is not None and json.loads(json.dumps(recorded)) != json.loads(
            json.dumps(dict(worlds.overrides))):
        differ = sorted(set(recorded) ^ set(worlds.overrides) | {
            k for k in set(recorded) & set(worlds.overrides) if recorded[k] != worlds.overrides[k]})
        raise ExperimentError(
            f"{path}: trained in an arena with overrides {recorded}, asked to evaluate in one "
            f"with {dict(worlds.overrides)} (differing: {differ}); pass the arena the policy "
            "was trained in (e.g. --sim-defaults) or retrain")
    trainer = make_tree_trainer(learning_setup(config, budget, worlds))
    return config, trainer, load_node_params(path, trainer, FIGHT_NODE)


def run_configurations(configs: SequenceT[Configuration], budget: str | Budget, key: jax.Array,
                       worlds: SimWorlds | None = None, out_dir: str | Path | None = None,
                       progress: bool = True,
                       on_result: Callable[[ConfigurationResult], None] | None = None,
                       finished: SequenceT[Any] = ()) -> list[Any]:
    """Train (where learned) and evaluate each configuration, one key each (`key`: one key,
    or stacked seed keys whose seeds each learned row trains together); the first
    `len(finished)` are taken from `finished` (a resumed run), their keys still drawn. Manual
    and Random are evaluated once, on the first seed's key."""
    budget = budget_of(budget)
    worlds = worlds or exp1_worlds()
    results = []
    row_keys = split_keys(as_seed_keys(key), len(configs))
    for i, config in enumerate(configs):
        k = row_keys[:, i]
        if i < len(finished):
            results.append(finished[i])
            continue
        if config.learned:
            r = train_configuration(config, budget, k, worlds, out_dir, progress)
        else:
            r = ConfigurationResult(config, evaluate_fixed(config, worlds, budget.eval_episodes,
                                                           k[0]))
        results.append(r)
        if on_result is not None:
            on_result(r)
    return results


def experiment_keys(seed: int, seeds: int = 1) -> jax.Array:
    """The stacked keys of seeds `seed` .. `seed + seeds - 1` (`train.nodes.seeds.seed_keys`);
    refuses fewer than one seed."""
    if isinstance(seeds, bool) or int(seeds) != seeds or seeds < 1:
        raise ExperimentError(f"seeds must be a whole number >= 1, got {seeds!r}")
    return seed_keys(range(int(seed), int(seed) + int(seeds)))


def run_experiment(experiment: str, out_dir: str | Path, budget: str | Budget = "full",
                   configs: SequenceT[str] | None = None, seed: int = 0,
                   overrides: Mapping[str, Any] | None = None, progress: bool = True,
                   command: str | None = None, resume: bool = False, seeds: int = 1
                   ) -> list[dict[str, Any]]:
    """Run an experiment (all its configurations, or the named ones) and write its results
    folder (see the module docstring) after every row. Returns the table rows. `resume`
    continues a cut run in the same folder from its first unfinished row. `seeds` learned
    seeds per row: `seed`, `seed + 1`, ... trained together."""
    chosen = (experiment_configurations(experiment) if configs is None
              else tuple(configuration(n, experiment) for n in configs))
    budget = budget_of(budget)
    worlds = exp1_worlds(overrides)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"experiment": experiment, "scenario": "skeleton_arena",
            "overrides": dict(EXP1_OVERRIDES if overrides is None else overrides),
            "budget": budget.__dict__, "seed": seed, "seeds": seeds, "command": command}

    finished = report.resumed(out, meta, [c.name for c in chosen], resume)
    done: list[Any] = list(finished)

    def record(r: ConfigurationResult) -> None:
        done.append(r)
        report.write_results(out, done, meta)  # after every row, so a cut run keeps its rows
        s = r.evaluation.summary()
        print(f"{r.config.name:>22}: reward {s['reward']['mean']:9.1f}  health "
              f"{s['health']['mean']:5.1f}  steps {s['steps']['mean']:6.1f}  "
              f"({r.training_steps} training ticks, {r.train_seconds:.0f} s)", flush=True)

    results = run_configurations(chosen, budget, experiment_keys(seed, seeds), worlds, out,
                                 progress, record, finished)
    return [r.row() for r in results]


__all__ = [
    "DQN_REPLAY_RATIO", "DQN_REWARD_SCALE", "DQN_SETTINGS", "EXP1", "EXP1_TEMPERATURE",
    "EXPERIMENTS", "FAST_DQN_REWARD_SCALE", "FIGHT_NODE", "KINDS", "PPO_ENTROPY_BONUS",
    "PREDICT_TEMPERATURE", "STALLED_SCORE",
    "THESIS_MEAN_REWARD", "Configuration", "ConfigurationResult", "configuration",
    "as_seed_keys", "check_temperature", "dqn_algorithm", "dqn_fast_algorithm", "evaluate_fixed",
    "evaluate_policies", "evaluate_policy", "evaluation_params", "experiment_configurations",
    "experiment_keys", "fight_validation", "validation_json", "figure13", "learning_setup",
    "learning_tree", "load_policy", "manual_tree", "mission_curve", "ppo_algorithm",
    "replay_gradient_steps",
    "run_configurations", "run_experiment", "save_policy", "seeds_curve",
    "train_configuration",
]

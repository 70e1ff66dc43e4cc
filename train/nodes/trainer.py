"""Training the learning nodes of a behaviour tree where they sit, thousands of worlds at a time.

    setup = TreeLearningSetup(
        tree=learning_tree, env=SimWorlds("skeleton_arena"),
        learners={"Fight": NodeLearner(DQNConfig(...), reward=fight_reward)},
        config=TreeConfig(num_worlds=1024, rollout_steps=8, total_steps=2_000_000))
    result = train_tree(setup, jax.random.key(0))
    result.params["Fight"]            # the node's trained network parameters

One *update* is a rollout chunk (`rollout_steps` ticks of every world, see `train.nodes.rollout`)
followed by the update of every non-frozen learning node from its own transitions, each with
its own algorithm, network, optimiser and buffer. `update(state)` runs `updates_per_call` of
them in one jitted `lax.scan`; `train_tree` drives it with `train.run.run_training` (progress
bar, metrics, checkpoints, NaN guard, exact resume).
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Mapping
from collections.abc import Sequence as SequenceT
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxbt.blackboard import Entry
from jaxbt.compile import CompiledTree
from jaxbt.compile import compile as compile_tree
from jaxbt.nodes import LearningNode, Node
from train.envs.worlds import Pool, WorldEnv
from train.io.checkpoint import describe_space, load_params, save_params
from train.io.run import run_training
from train.nodes.guard import guard_code, guard_names
from train.nodes.learners import BoundLearner, NodeLearner, NodeLearnerError, NodeState
from train.nodes.rewards import RewardFn
from train.nodes.rollout import NodeSteps, RolloutCarry, TreeRollout


@dataclass(frozen=True)
class TreeConfig:
    """Settings of a tree training run (the per-node ones live in each `NodeLearner`).

    `total_steps` counts world ticks summed over worlds; one update is `num_worlds *
    rollout_steps` of them. `pool_size` worlds are generated ahead for resets. `nodes` is filled
    in by `make_tree_trainer` with each learner's settings, so checkpoints record them.
    """

    num_worlds: int = 256
    rollout_steps: int = 8
    total_steps: int = 204_800
    updates_per_call: int = 10
    pool_size: int = 256
    nodes: tuple = ()

    def __post_init__(self) -> None:
        for name in ("num_worlds", "rollout_steps", "total_steps", "updates_per_call",
                     "pool_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"TreeConfig.{name} must be an int >= 1, got {value!r}")
        if self.num_updates < 1:
            raise ValueError(
                f"TreeConfig.total_steps={self.total_steps} is less than one update "
                f"(num_worlds * rollout_steps = {self.steps_per_update})")
        if self.num_updates % self.updates_per_call:
            raise ValueError(
                f"TreeConfig.updates_per_call={self.updates_per_call} must divide the number of "
                f"updates {self.num_updates} (total_steps // (num_worlds * rollout_steps))")

    @property
    def steps_per_update(self) -> int:
        return self.num_worlds * self.rollout_steps

    @property
    def num_updates(self) -> int:
        return self.total_steps // self.steps_per_update

    def replace(self, **changes: Any) -> TreeConfig:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True, eq=False)
class TreeLearningSetup:
    """A tree, the worlds it acts in and how each learning node learns.

    `tree` is a tree description (compiled here against `env`'s observation and command, with
    `blackboard`) or a `CompiledTree` (recompiled with the learners' policies). Learning nodes
    without an entry in `learners` keep their compiled policy and receive no parameters.
    `mission_reward` (optional) is summed over each mission for the metrics.
    """

    tree: Node | CompiledTree
    env: WorldEnv
    learners: Mapping[str, NodeLearner]
    config: TreeConfig = TreeConfig()
    blackboard: SequenceT[Entry] = ()
    mission_reward: RewardFn | None = None


@struct.dataclass
class TreeTrainerState:
    """Everything a tree run needs to continue exactly (checkpoint this)."""

    world_fields: ClassVar[tuple[str, ...]] = ("carry",)  # leaves leading with the worlds
    nodes: dict[str, NodeState]
    carry: RolloutCarry
    pool: Pool
    key: jax.Array
    update_step: jax.Array
    env_steps: jax.Array

    @property
    def params(self) -> dict[str, Any]:
        """Each learning node's network parameters by name."""
        return {name: s.params for name, s in self.nodes.items()}

    @property
    def target_params(self) -> dict[str, Any]:
        return {name: s.target_params for name, s in self.nodes.items()}


class TreeTrainer:
    """The pure functions of one tree run (the interface `train.run.run_training` drives):
    `init(key) -> TreeTrainerState`, `update(state) -> (state, metrics)` with metrics per
    update (leading axis `updates_per_call`), plus acting/evaluation helpers."""

    def __init__(self, setup: TreeLearningSetup) -> None:
        cfg = setup.config
        self.setup = setup
        source = setup.tree.root if isinstance(setup.tree, CompiledTree) else setup.tree
        if not isinstance(source, Node):
            raise TypeError(f"TreeLearningSetup.tree must be a Node or CompiledTree, got "
                            f"{type(setup.tree).__name__}")
        learning = {n.name: n for n in _iter_learning(source)}
        for name in setup.learners:
            if name not in learning:
                raise NodeLearnerError(
                    f"learners[{name!r}]: the tree has no learning node of that name "
                    f"(learning nodes: {sorted(learning)})")
        self.learners = {
            name: BoundLearner(name, learning[name], spec, cfg.num_worlds, cfg.rollout_steps,
                               cfg.total_steps)
            for name, spec in setup.learners.items()}
        old = setup.tree.policies if isinstance(setup.tree, CompiledTree) else {}
        policies = {k: v for k, v in old.items() if k not in self.learners}
        policies.update({name: b.policy() for name, b in self.learners.items()})
        if isinstance(setup.tree, CompiledTree):
            self.tree = compile_tree(source, setup.env.example_obs(),
                                     setup.tree.command_template, setup.tree.layout.entries,
                                     policies, setup.tree.name)
        else:
            self.tree = compile_tree(source, setup.env.example_obs(), setup.env.command,
                                     setup.blackboard, policies)
        self.config = cfg.replace(nodes=tuple(
            (name, b.learner.kind, b.learner.frozen, b.learner.not_ticked,
             b.learner.time_limit_bootstraps, b.learner.credit, b.config)
            for name, b in self.learners.items()))
        self.num_updates = cfg.num_updates
        self.rollout = TreeRollout(self.tree, setup.env, self.learners, cfg.num_worlds,
                                   cfg.rollout_steps, setup.mission_reward)

    # ------------------------------------------------------------ parameters for the tick

    def act_params(self, params: Mapping[str, Any], explore: Mapping[str, Any] | None = None,
                   temperature: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """What `tree.tick` takes as `params`: per learner `{"net", "explore"}`; explore
        defaults to 0 (greedy); a DQN node named in `temperature` samples a softmax of its
        Q-values (see `train.nodes.learners`)."""
        explore, temperature = explore or {}, temperature or {}
        return {name: b.act_params(params[name], explore.get(name, 0.0), temperature.get(name))
                for name, b in self.learners.items()}

    def greedy_params(self, params: Mapping[str, Any]) -> dict[str, Any]:
        """Tick parameters with every learner acting greedily (for evaluation)."""
        return self.act_params(params)

    def init_params(self, key: jax.Array) -> dict[str, Any]:
        keys = jax.random.split(key, max(len(self.learners), 1))
        return {name: b.init_params(k) for (name, b), k in zip(self.learners.items(), keys,
                                                               strict=False)}

    # ------------------------------------------------------------ the run

    def init(self, key: jax.Array) -> TreeTrainerState:
        cfg = self.config
        k_nodes, k_pool, k_worlds, k_run = jax.random.split(key, 4)
        node_keys = jax.random.split(k_nodes, max(len(self.learners), 1))
        nodes = {name: b.init(k) for (name, b), k in zip(self.learners.items(), node_keys,
                                                        strict=False)}
        pool = self.setup.env.make_pool(k_pool, cfg.pool_size)
        params = self.act_params({name: s.params for name, s in nodes.items()})
        carry = self.rollout.init(k_worlds, params)
        zero = jnp.zeros((), jnp.int32)
        return TreeTrainerState(nodes, carry, pool, k_run, zero, zero)

    def update_once(self, state: TreeTrainerState, _: Any = None
                    ) -> tuple[TreeTrainerState, dict]:
        cfg = self.config
        key, k_roll, k_learn = jax.random.split(state.key, 3)
        explore = {name: b.explore(state.nodes[name], state.env_steps)
                   for name, b in self.learners.items()}
        params = self.act_params(state.params, explore)
        carry, (emitted, stats) = self.rollout.run(params, state.carry, state.pool, k_roll)
        env_steps = state.env_steps + cfg.steps_per_update
        learn_keys = jax.random.split(k_learn, max(len(self.learners), 1))
        nodes, metrics = {}, {}
        for (name, b), k in zip(self.learners.items(), learn_keys, strict=False):
            steps: NodeSteps = emitted[name]
            nodes[name], m = b.update(state.nodes[name], steps.transition, steps.valid,
                                      steps.extras, state.env_steps, env_steps, k)
            metrics[name] = {**m, **_episode_stats(steps.episode_done, steps.episode_return,
                                                   steps.episode_length),
                             "ticked": steps.valid.mean()}
        mission = _episode_stats(stats.mission_done, stats.mission_return, stats.mission_length)
        if self.setup.mission_reward is None:
            mission.pop("episode_return")
        metrics["mission"] = mission
        metrics["guard"] = guard_code(carry.world, stats.obs_finite, emitted)
        metrics["env_steps"] = env_steps
        state = TreeTrainerState(nodes, carry, state.pool, key, state.update_step + 1,
                                 env_steps)
        return state, metrics

    def update(self, state: TreeTrainerState) -> tuple[TreeTrainerState, dict]:
        return jax.lax.scan(self.update_once, state, None, length=self.config.updates_per_call)

    def guard_names(self, state: TreeTrainerState) -> list[str]:
        """What each value of the `guard` metric names (`train.nodes.guard`)."""
        def emitted_of(s):
            params = self.act_params(s.params)
            return self.rollout.run(params, s.carry, s.pool, s.key)[1]

        emitted, stats = jax.eval_shape(emitted_of, state)
        return guard_names(state.carry.world, stats.obs_finite, emitted)


def _iter_learning(root: Node) -> list[LearningNode]:
    out, stack = [], [root]
    while stack:
        node = stack.pop()
        if isinstance(node, LearningNode):
            out.append(node)
        stack.extend(node.children)
    return out


def _episode_stats(done: jax.Array, returns: jax.Array, lengths: jax.Array) -> dict:
    """Episodes finished in an update: count, mean return and length (NaN where none ended)."""
    count = done.sum()
    denom = jnp.maximum(count, 1)
    nan = jnp.asarray(jnp.nan, jnp.float32)
    return {
        "episodes": count.astype(jnp.int32),
        "episode_return": jnp.where(count > 0, returns.sum() / denom, nan),
        "episode_length": jnp.where(count > 0, lengths.sum() / denom, nan),
    }


def make_tree_trainer(setup: TreeLearningSetup) -> TreeTrainer:
    """Bind every learner to its node and compile the tree with their policies."""
    return TreeTrainer(setup)


class TreeTrainResult(NamedTuple):
    """What `train_tree` returns: each learning node's parameters, the final state, the
    per-update history (float64 columns, e.g. "tree/Fight/episode_return",
    "tree/mission/episode_length", "env_steps") and the trainer (for `act_params`, `tree`)."""

    params: dict[str, Any]
    state: TreeTrainerState
    history: dict[str, np.ndarray]
    trainer: TreeTrainer


def train_tree(
    setup: TreeLearningSetup,
    key: jax.Array,
    total_steps: int | None = None,
    checkpoint_dir: str | os.PathLike | None = None,
    log_dir: str | os.PathLike | None = None,
    progress: bool = True,
    resume: bool = False,
    checkpoint_every: int = 1,
    stop_after: int | None = None,
    devices: Any = None,
) -> TreeTrainResult:
    """Train every non-frozen learning node of `setup` for `total_steps` world ticks (default
    the config's), with a progress bar, metrics (CSV/TensorBoard under `log_dir`), atomic
    checkpoints under `checkpoint_dir` (`resume=True` continues one exactly) and a NaN guard.
    `stop_after` stops after that many updates (a multiple of `updates_per_call`) of the run,
    which a later call with `resume=True` finishes as if it had never stopped. `devices` (a
    count, devices or a mesh, see `train.io.distributed.world_mesh`) splits the worlds over
    that many devices; in a multi-process run all processes' devices are used by default."""
    trainer, updates = prepare_run(setup, total_steps, stop_after, "train_tree")
    state, history = run_training(trainer, key, updates, checkpoint_dir, log_dir,
                                  progress, resume, checkpoint_every, mesh=devices)
    if stop_after is None:
        for name, why in untrained_nodes(trainer, history).items():
            warnings.warn(f"learning node {name!r} finished training without a gradient step: "
                          f"{why}", UntrainedNodeWarning, stacklevel=2)
    return TreeTrainResult(state.params, state, history, trainer)


class UntrainedNodeWarning(UserWarning):
    """A learning node ended its training run with its initial parameters."""


def untrained_nodes(trainer: TreeTrainer, history: Mapping[str, Any]) -> dict[str, str]:
    """The non-frozen nodes whose `grad_steps` in `history` never rose above 0, each with why:
    a node learns from its own transitions only, so one ticked rarely (or credited per option)
    can end a run with fewer than its algorithm's `learning_starts`."""
    out = {}
    for name, b in trainer.learners.items():
        steps = history.get(f"tree/{name}/grad_steps")
        if b.learner.frozen or steps is None or np.size(steps) == 0:
            continue
        if float(np.max(np.asarray(steps))) > 0:
            continue
        seen = history.get(f"tree/{name}/buffer_size")
        starts = getattr(b.config, "learning_starts", None)
        out[name] = (f"it stored {int(np.max(np.asarray(seen))) if seen is not None else '?'} "
                     f"transitions, and its learning_starts is {starts}")
    return out


def prepare_run(setup: TreeLearningSetup, total_steps: int | None, stop_after: int | None,
                caller: str) -> tuple[TreeTrainer, int]:
    """The trainer of `setup` (with `total_steps` if given) and the updates to run now
    (`stop_after`, default all), checked: what `train_tree` and `train_seeds` share."""
    if total_steps is not None:
        setup = dataclasses.replace(setup, config=setup.config.replace(total_steps=total_steps))
    trainer = make_tree_trainer(setup)
    updates = trainer.num_updates if stop_after is None else int(stop_after)
    if not 1 <= updates <= trainer.num_updates:
        raise ValueError(f"{caller}: stop_after={stop_after} must be in [1, "
                         f"{trainer.num_updates}] (the run's updates)")
    return trainer, updates


# ---------------------------------------------------------------- one node's parameters


def node_meta(trainer: TreeTrainer, name: str) -> dict[str, Any]:
    """What identifies a node's policy: its spaces, algorithm and network shape."""
    if name not in trainer.learners:
        raise KeyError(f"no learner named {name!r} (learners: {sorted(trainer.learners)})")
    b = trainer.learners[name]
    cfg = b.config
    net = {"widths": list(cfg.widths), "activation": cfg.activation}
    if b.learner.kind == "dqn":
        net["dueling"] = cfg.dueling
    else:
        net["shared_torso"] = cfg.shared_torso
    from jaxbt.learning import observation_space

    return {"algorithm": b.learner.kind, "network": net,
            "observation_space": describe_space(observation_space(b.node)),
            "action_space": describe_space(b.action_space)}


def save_node_params(path: str | os.PathLike, trainer: TreeTrainer, name: str, params: Any
                     ) -> os.PathLike:
    """Save one learning node's network parameters with its spaces and network shape."""
    return save_params(path, params, {"node": name, **node_meta(trainer, name)})


def load_node_params(path: str | os.PathLike, trainer: TreeTrainer, name: str) -> Any:
    """Load parameters saved by `save_node_params` for node `name` of `trainer`'s tree (any
    tree: the node may be named differently); refuses other spaces or network shapes."""
    template = jax.eval_shape(trainer.learners[name].init_params, jax.random.key(0))
    params, _ = load_params(path, template, expect_meta=node_meta(trainer, name))
    return params


__all__ = [
    "TreeConfig", "TreeLearningSetup", "TreeTrainResult", "TreeTrainer", "TreeTrainerState",
    "UntrainedNodeWarning", "load_node_params", "make_tree_trainer", "node_meta", "prepare_run",
    "save_node_params", "train_tree", "untrained_nodes",
]

"""One learning node's learner: its declaration (`NodeLearner`) and the algorithm's learner
(`train.algos.learner`) bound to the node's spaces (`BoundLearner`).

Inside the tick a learning node's policy reads `params[node.name]`, the learner's
`act_params(net, explore, temperature)`: `{"net", "explore"}` (DQN's epsilon, or for PPO 1
(sample) / 0 (greedy)), and for a DQN node optionally `"temperature"` (f32, in the reward's own
units), which samples from the softmax of its Q-values instead of acting epsilon-greedily.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from jaxbt.learning import action_nvec, action_space, is_multi, observation_size
from jaxbt.nodes import LearningNode
from train.algos import dqn, networks, ppo
from train.algos.learner import Batch, Learner, LearnerState
from train.core import ActionSpec, Transition
from train.nodes.rewards import RewardFn, TerminalFn

NOT_TICKED_MODES = ("terminal", "truncate")
CREDIT_MODES = ("tick", "option")


class NodeLearnerError(ValueError):
    """A learning node's declaration that cannot work (names the node and the field)."""


@dataclass(frozen=True, eq=False)
class NodeLearner:
    """How one learning node learns.

    - `algorithm`: a `DQNConfig` or `PPOConfig`; its network (`widths`, `activation`), optimiser,
      DQN's buffer/exploration/target settings and PPO's epochs/minibatches/GAE are used. Its
      `num_envs`, `train_freq`/`n_steps` and `total_timesteps` are replaced by the tree run's.
    - `reward(obs, next_obs, node) -> f32` after each tick the node was ticked in; `terminal`
      (same arguments, bool) ends its episode without bootstrapping where true (or None).
    - `frozen`: acts greedily with fixed `init_params` (or its initial ones), never updated.
    - `not_ticked`: what an episode that ends because the node was not ticked next tick is:
      "terminal" (no bootstrap; the thesis's behaviour, the default: its nodes ran as
      Stable-Baselines gym environments whose `done=True` there cut the return) or "truncate"
      (bootstrap from the node's observation at the next tick).
    - `time_limit_bootstraps`: a mission cut by the time limit bootstraps (True, the default:
      the state is not terminal) or is treated as terminal (False, as Stable-Baselines 2 did).
    - `reward_scale`: the node learns from `reward_scale * reward` (Table 2's +-1000 events
      make TD errors of thousands; scaled, they fit the Huber loss's linear-quadratic knee).
      Episode returns in the metrics stay in the reward's own units.
    - `credit`: "tick" (a transition per tick, the thesis's) or "option" (DQN only: a choice
      that keeps its RUNNING child is one semi-MDP transition until that child returns, with
      gamma^k bootstrapping; see `train.nodes.rollout`), for learning control nodes whose
      children run for many ticks.
    """

    algorithm: dqn.DQNConfig | ppo.PPOConfig
    reward: RewardFn
    terminal: TerminalFn | None = None
    frozen: bool = False
    not_ticked: str = "terminal"
    time_limit_bootstraps: bool = True
    init_params: Any = None
    reward_scale: float = 1.0
    credit: str = "tick"

    def __post_init__(self) -> None:
        if not isinstance(self.algorithm, (dqn.DQNConfig, ppo.PPOConfig)):
            raise NodeLearnerError(
                f"NodeLearner.algorithm must be a DQNConfig or PPOConfig, got "
                f"{type(self.algorithm).__name__}")
        if not callable(self.reward):
            raise NodeLearnerError("NodeLearner.reward must be callable (obs, next_obs, node)")
        if self.terminal is not None and not callable(self.terminal):
            raise NodeLearnerError("NodeLearner.terminal must be callable or None")
        if self.not_ticked not in NOT_TICKED_MODES:
            raise NodeLearnerError(
                f"NodeLearner.not_ticked must be one of {NOT_TICKED_MODES}, got "
                f"{self.not_ticked!r}")
        if self.credit not in CREDIT_MODES:
            raise NodeLearnerError(
                f"NodeLearner.credit must be one of {CREDIT_MODES}, got {self.credit!r}")
        if self.credit == "option" and not isinstance(self.algorithm, dqn.DQNConfig):
            raise NodeLearnerError("NodeLearner.credit='option' is semi-MDP Q-learning: it needs "
                                   "a DQNConfig")
        if self.credit == "option" and self.algorithm.n_step > 1:
            raise NodeLearnerError("NodeLearner.credit='option' emits one transition per option, "
                                   "not per tick: it takes DQNConfig.n_step=1, got "
                                   f"{self.algorithm.n_step}")
        if not (isinstance(self.reward_scale, (int, float)) and self.reward_scale > 0):
            raise NodeLearnerError(
                f"NodeLearner.reward_scale must be a number > 0, got {self.reward_scale!r}")

    @property
    def kind(self) -> str:
        """The algorithm's name ("dqn" or "ppo")."""
        return "dqn" if isinstance(self.algorithm, dqn.DQNConfig) else "ppo"


NodeState = LearnerState
"""A node learner's state is its algorithm's `LearnerState` (frozen nodes: only params)."""


class BoundLearner:
    """A NodeLearner bound to its node: the algorithm's learner over the node's spaces, with the
    tree run's world count, chunk length and total ticks, plus freezing and reward scaling."""

    def __init__(self, name: str, node: LearningNode, learner: NodeLearner, num_worlds: int,
                 rollout_steps: int, total_steps: int) -> None:
        self.name = name
        self.node = node
        self.learner = learner
        self.obs_size = observation_size(node)
        self.nvec = action_nvec(node)
        self.spec = ActionSpec(self.nvec, not is_multi(node))
        self.action_space = action_space(node)
        self.num_worlds, self.rollout_steps = num_worlds, rollout_steps
        self.total_steps = total_steps
        cfg = learner.algorithm
        # A node explores on its epsilon schedule from the first tick (Stable-Baselines 2, the
        # thesis's library); its buffer holds at least one tick of every world.
        tree_run = dict(num_envs=num_worlds, total_timesteps=total_steps, updates_per_call=1)
        if isinstance(cfg, dqn.DQNConfig):
            chunk = num_worlds * rollout_steps
            tree_run.update(train_freq=rollout_steps, random_until_learning_starts=False,
                            buffer_size=max(cfg.buffer_size,
                                            chunk if learner.frozen else num_worlds))
        else:
            tree_run.update(n_steps=rollout_steps)
        try:
            self.config = cfg.replace(**tree_run)
        except ValueError as err:
            raise NodeLearnerError(f"learning node {name!r}: {err}") from err
        self.algo: Learner = self.config.learner(self.spec, self.obs_size, learner.reward_scale,
                                                 discounted=learner.credit == "option")
        self.network = self.algo.network

    # ------------------------------------------------------------ acting

    def policy(self) -> Callable[..., tuple[jax.Array, dict]]:
        """The policy the tick calls: `(params, obs_vec, mask, key) -> (action, extras)`."""
        return self.algo.act

    def explore(self, state: NodeState, env_steps: jax.Array) -> jax.Array:
        """The exploration setting for the next rollout (0 when frozen)."""
        if self.learner.frozen:
            return jnp.zeros((), jnp.float32)
        return self.algo.explore(state, env_steps)

    def act_params(self, net_params: Any, explore: Any = 0.0, temperature: Any = None
                   ) -> dict[str, Any]:
        """The node's tick parameters; `temperature` (DQN only) switches it to softmax
        sampling over its Q-values in reward units."""
        try:
            return self.algo.act_params(net_params, explore, temperature)
        except ValueError as err:
            raise NodeLearnerError(f"learning node {self.name!r}: {err}") from err

    # ------------------------------------------------------------ state

    def example_transition(self) -> Transition:
        from train.core import example_transition

        return example_transition(self.obs_size, self.spec)

    def init_params(self, key: jax.Array) -> Any:
        if self.learner.init_params is not None:
            return jax.tree.map(jnp.asarray, self.learner.init_params)
        return networks.init_batched(self.network, key, jnp.zeros((self.obs_size,), jnp.float32))

    def init(self, key: jax.Array) -> NodeState:
        params = self.init_params(key)
        if self.learner.frozen:
            zero = jnp.zeros((), jnp.int32)
            return NodeState(params, None, None, None, zero, zero)
        return self.algo.init(key, params)

    # ------------------------------------------------------------ learning

    def update(self, state: NodeState, transitions: Transition, valid: jax.Array, extras: dict,
               env_steps_before: jax.Array, env_steps: jax.Array, key: jax.Array
               ) -> tuple[NodeState, dict[str, jax.Array]]:
        """Learn from one rollout chunk: time-major (T, N) transitions, `valid` where the node
        was ticked (only those are learnt from)."""
        if self.learner.frozen:
            return state, {}
        if self.learner.reward_scale != 1.0:
            transitions = transitions.replace(
                reward=transitions.reward * jnp.float32(self.learner.reward_scale))
        return self.algo.update(state, Batch(transitions, extras, valid), key, env_steps_before,
                                env_steps)


__all__ = ["BoundLearner", "NodeLearner", "NodeLearnerError", "NodeState"]

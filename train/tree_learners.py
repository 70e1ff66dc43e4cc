"""One learning node's learner: its declaration, the policy it runs inside the tick, its state
(network parameters, optimiser, replay buffer) and its update from the transitions it received.

Inside the tick a learning node's policy reads `params[node.name]`, which during training is
`{"net": network parameters, "explore": f32}`: DQN's epsilon, or for PPO 1 (sample) / 0 (greedy).
A DQN node's parameters may also hold `"temperature"` (f32, in the reward's own units): it then
samples from the softmax of its Q-values over that temperature instead of acting
epsilon-greedily (Stable-Baselines 2's DQN `predict(deterministic=False)` at temperature 1;
SB2's default `predict` is the argmax).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxbt.learning import action_nvec, action_space, is_multi, observation_size
from jaxbt.nodes import LearningNode
from train import dqn, networks, ppo
from train.buffers import ReplayBuffer, buffer_init, buffer_sample
from train.envs import ActionSpec
from train.rewards import RewardFn, TerminalFn
from train.types import Transition

NOT_TICKED_MODES = ("terminal", "truncate")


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
    """

    algorithm: dqn.DQNConfig | ppo.PPOConfig
    reward: RewardFn
    terminal: TerminalFn | None = None
    frozen: bool = False
    not_ticked: str = "terminal"
    time_limit_bootstraps: bool = True
    init_params: Any = None
    reward_scale: float = 1.0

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
        if not (isinstance(self.reward_scale, (int, float)) and self.reward_scale > 0):
            raise NodeLearnerError(
                f"NodeLearner.reward_scale must be a number > 0, got {self.reward_scale!r}")

    @property
    def kind(self) -> str:
        return "dqn" if isinstance(self.algorithm, dqn.DQNConfig) else "ppo"


@struct.dataclass
class NodeState:
    """A node learner's state; fields a learner does not use are None (PPO: no target or
    buffer; frozen: only params)."""

    params: Any
    target_params: Any
    opt_state: Any
    buffer: ReplayBuffer | None
    seen: jax.Array  # i32 valid transitions received so far
    grad_steps: jax.Array  # i32


class BoundLearner:
    """A NodeLearner bound to its node: network, spaces, optimiser, policy and update."""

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
        try:
            if learner.kind == "dqn":
                self.config = cfg.replace(num_envs=num_worlds, train_freq=rollout_steps,
                                          total_timesteps=total_steps, updates_per_call=1,
                                          buffer_size=max(cfg.buffer_size, num_worlds))
                self.network: nn.Module = dqn.make_network(self.config, self.spec)
                self.tx = dqn.make_optimizer(self.config)
            else:
                self.config = cfg.replace(num_envs=num_worlds, n_steps=rollout_steps,
                                          total_timesteps=total_steps, updates_per_call=1)
                self.network = ppo.make_network(self.config, self.spec)
                self.tx = ppo.make_optimizer(self.config)
        except ValueError as err:
            raise NodeLearnerError(f"learning node {name!r}: {err}") from err
        if learner.kind == "dqn" and not learner.frozen:
            chunk = num_worlds * rollout_steps
            if self.config.buffer_size < chunk:
                raise NodeLearnerError(
                    f"learning node {name!r}: DQN buffer_size={self.config.buffer_size} must hold "
                    f"one rollout chunk (num_worlds * rollout_steps = {chunk})")

    # ------------------------------------------------------------ acting

    def policy(self) -> Callable[..., tuple[jax.Array, dict]]:
        """The policy the tick calls: `(params, obs_vec, mask, key) -> (action, extras)`."""
        network, spec = self.network, self.spec
        if self.learner.kind == "dqn":
            scale = float(self.learner.reward_scale)

            def dqn_policy(p, obs, mask, key):
                if "temperature" in p:  # Q-values back in reward units, then a softmax sample
                    q = network.apply(p["net"], obs) / (scale * p["temperature"])
                    return networks.sample_action(key, spec, networks.apply_mask(q, mask)), {}
                action, _ = dqn.policy_step(network, spec, p["net"], obs, mask, key, p["explore"])
                return action, {}

            return dqn_policy

        def ppo_policy(p, obs, mask, key):
            logits, value = network.apply(p["net"], obs)
            logits = networks.apply_mask(logits, mask)
            sampled = networks.sample_action(key, spec, logits)
            greedy = networks.greedy_action(spec, logits)
            action = jnp.where(p["explore"] > 0, sampled, greedy)
            return action, {"log_prob": networks.log_prob(spec, logits, action), "value": value}

        return ppo_policy

    def explore(self, state: NodeState, env_steps: jax.Array) -> jax.Array:
        """The exploration setting for the next rollout (0 when frozen)."""
        if self.learner.frozen:
            return jnp.zeros((), jnp.float32)
        if self.learner.kind == "dqn":
            return jnp.asarray(dqn.epsilon_at(self.config, env_steps), jnp.float32)
        return jnp.ones((), jnp.float32)

    def act_params(self, net_params: Any, explore: Any = 0.0, temperature: Any = None
                   ) -> dict[str, Any]:
        """The node's tick parameters; `temperature` (DQN only) switches it to softmax
        sampling over its Q-values in reward units."""
        params = {"net": net_params, "explore": jnp.asarray(explore, jnp.float32)}
        if temperature is not None:
            if self.learner.kind != "dqn":
                raise NodeLearnerError(f"learning node {self.name!r}: a softmax temperature "
                                       "is for DQN nodes (PPO samples its own policy)")
            params["temperature"] = jnp.asarray(temperature, jnp.float32)
        return params

    # ------------------------------------------------------------ state

    def example_transition(self) -> Transition:
        obs = jnp.zeros((self.obs_size,), jnp.float32)
        action = (jnp.zeros((), jnp.int32) if self.spec.scalar
                  else jnp.zeros((len(self.nvec),), jnp.int32))
        mask = jnp.ones((self.spec.n_logits,), bool)
        flag = jnp.zeros((), bool)
        return Transition(obs, action, jnp.zeros((), jnp.float32), flag, flag, obs, mask, mask)

    def init_params(self, key: jax.Array) -> Any:
        if self.learner.init_params is not None:
            return jax.tree.map(jnp.asarray, self.learner.init_params)
        return self.network.init(key, jnp.zeros((self.obs_size,), jnp.float32))

    def init(self, key: jax.Array) -> NodeState:
        params = self.init_params(key)
        zero = jnp.zeros((), jnp.int32)
        if self.learner.frozen:
            return NodeState(params, None, None, None, zero, zero)
        if self.learner.kind == "dqn":
            buffer = buffer_init(self.example_transition(), self.config.buffer_size)
            return NodeState(params, params, self.tx.init(params), buffer, zero, zero)
        return NodeState(params, None, self.tx.init(params), None, zero, zero)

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
        if self.learner.kind == "dqn":
            return self._update_dqn(state, transitions, valid, env_steps_before, env_steps, key)
        return self._update_ppo(state, transitions, valid, extras, key)

    def _update_dqn(self, state, transitions, valid, env_steps_before, env_steps, key):
        cfg = self.config
        flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), transitions)
        flat = flat.replace(next_mask=allow_all_if_empty(flat.next_mask, self.nvec))
        valid = valid.reshape(-1)
        buffer = add_valid(state.buffer, flat, valid)
        seen = state.seen + valid.sum(dtype=jnp.int32)
        learning = (seen >= cfg.learning_starts) & (buffer.size >= 1)

        def learn(carry, k):
            params, opt_state = carry
            batch = buffer_sample(k, buffer, cfg.batch_size)
            params, opt_state, metrics = dqn.update_from_batch(
                self.network, self.spec, cfg, self.tx, params, state.target_params, opt_state,
                batch)
            return (params, opt_state), metrics

        def do_learn(args):
            carry, metrics = jax.lax.scan(learn, args, jax.random.split(key, cfg.gradient_steps))
            return carry, jax.tree.map(jnp.mean, metrics)

        def skip_learn(args):
            zero = jnp.zeros((), jnp.float32)
            return args, {"loss": zero, "q_mean": zero, "td_abs": zero}

        (params, opt_state), metrics = jax.lax.cond(
            learning, do_learn, skip_learn, (state.params, state.opt_state))
        interval = cfg.target_update_interval
        crossed = (env_steps // interval) > (env_steps_before // interval)
        target = jax.tree.map(
            lambda new, old: jnp.where(learning & crossed, new, old),
            dqn.update_target(cfg, params, state.target_params), state.target_params)
        grad_steps = state.grad_steps + jnp.where(learning, cfg.gradient_steps, 0)
        metrics = {**metrics, "epsilon": dqn.epsilon_at(cfg, env_steps),
                   "buffer_size": buffer.size, "grad_steps": grad_steps}
        return state.replace(params=params, target_params=target, opt_state=opt_state,
                             buffer=buffer, seen=seen, grad_steps=grad_steps), metrics

    def _update_ppo(self, state, transitions, valid, extras, key):
        cfg = self.config
        tr = transitions.replace(terminated=transitions.terminated | ~valid)
        rollout = ppo.Rollout(tr, extras["log_prob"], extras["value"],
                              valid.astype(jnp.float32))
        params, opt_state, metrics = ppo.update_from_rollout(
            self.network, self.spec, cfg, self.tx, state.params, state.opt_state, rollout, key)
        # A chunk in which the node was never ticked teaches nothing: keep the old state.
        any_valid = valid.any()
        params = jax.tree.map(lambda n, o: jnp.where(any_valid, n, o), params, state.params)
        opt_state = jax.tree.map(lambda n, o: jnp.where(any_valid, n, o), opt_state,
                                 state.opt_state)
        steps = cfg.update_epochs * cfg.num_minibatches
        grad_steps = state.grad_steps + jnp.where(any_valid, steps, 0)
        seen = state.seen + valid.sum(dtype=jnp.int32)
        return state.replace(params=params, opt_state=opt_state, seen=seen,
                             grad_steps=grad_steps), {**metrics, "grad_steps": grad_steps}


def add_valid(buffer: ReplayBuffer, items: Any, valid: jax.Array) -> ReplayBuffer:
    """Write only the items where `valid` (leading axis n <= capacity), oldest overwritten
    first: valid items are moved to the front (stable) and the rest of the slots keep their
    data."""
    n = valid.shape[0]
    cap = buffer.capacity
    if n > cap:
        raise ValueError(f"cannot add {n} items to a buffer of capacity {cap}")
    order = jnp.argsort(~valid, stable=True)
    count = valid.sum(dtype=jnp.int32)
    write = jnp.arange(n) < count
    idx = (buffer.position + jnp.arange(n)) % cap

    def put(d: jax.Array, x: jax.Array) -> jax.Array:
        x = x[order].astype(d.dtype)
        keep = d[idx]
        w = write.reshape((n,) + (1,) * (x.ndim - 1))
        return d.at[idx].set(jnp.where(w, x, keep))

    data = jax.tree.map(put, buffer.data, items)
    return ReplayBuffer(data=data, position=(buffer.position + count) % cap,
                        size=jnp.minimum(buffer.size + count, cap))


def allow_all_if_empty(mask: jax.Array, nvec: tuple[int, ...]) -> jax.Array:
    """Per sub-action, a mask with nothing allowed becomes all allowed (a next state in which
    the node could not act gives no information about its choices; this keeps targets finite)."""
    offsets = np.cumsum((0,) + tuple(nvec))
    parts = []
    for g in range(len(nvec)):
        m = mask[..., offsets[g]:offsets[g + 1]]
        parts.append(jnp.where(m.any(axis=-1, keepdims=True), m, True))
    return jnp.concatenate(parts, axis=-1)


__all__ = ["BoundLearner", "NodeLearner", "NodeLearnerError", "NodeState", "add_valid",
           "allow_all_if_empty"]

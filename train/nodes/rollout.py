"""The rollout through a tree: one `lax.scan` of tick -> world step -> rewards over a batch of
worlds, recording each learning node's transitions.

Timing (the thesis's rule, Section 8.1): every learning node acts during the tick; after the
world step, each node that was ticked gets its reward for that tick. Whether its episode goes
on is only known at the next tick (was it ticked again?), so the transition of tick t is
completed and emitted at scan step t + 1 (a pending transition rides the carry, also across
rollout chunks). A node's episode ends when:
- it is not ticked at the next tick: terminated or truncated per its `not_ticked` setting
  (truncated bootstraps from its observation at that tick);
- its terminal function says so (terminated);
- the mission ends: terminated by an event, truncated at the time limit (bootstrapping from the
  node's observation of the final state, or terminated if `time_limit_bootstraps` is False).
Finished worlds are replaced from a pool and their tree state is reset, inside the scan.

A node with option credit (`NodeLearner.credit="option"`, semi-MDP Q-learning) treats each choice
as an option: consecutive ticks in which it chose the same child and that child was RUNNING are
one transition, from the tick of the choice to the tick after the child returned SUCCESS or
FAILURE (or the node was not ticked, or re-chose another child, or the mission ended), with the
discounted sum of the k ticks' rewards and the discount gamma^k for the bootstrap. In a reactive
tree the node is asked again every tick; a re-choice of the running child continues the option,
a different child cuts it there (bootstrapping from the state of the re-choice).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxbt.blackboard import BlackboardView
from jaxbt.compile import CompiledTree
from jaxbt.layout import TreeState
from jaxbt.learning import can_act, observe_node
from jaxbt.nodes import LearningNode
from jaxbt.status import RUNNING, STATUS_DTYPE
from train.core import Transition
from train.envs.worlds import Pool, WorldEnv
from train.nodes.learners import BoundLearner
from train.nodes.rewards import NodeTrace, RewardFn


@struct.dataclass
class Pending:
    """Per world, the tick-t half of a node's transition, waiting for tick t + 1."""

    valid: jax.Array  # the node was ticked (and could act) at tick t
    obs: jax.Array
    action: jax.Array
    mask: jax.Array
    extras: Any
    reward: jax.Array
    status: jax.Array  # what the node returned at tick t
    terminal: jax.Array  # the node's terminal function fired
    mission_terminated: jax.Array
    mission_truncated: jax.Array
    final_obs: jax.Array  # the node's observation of the state after the step (before reset)
    final_mask: jax.Array


@struct.dataclass
class Option:
    """Per world, the option a node with option credit is running: the tick it was chosen in
    (observation, action, mask, extras) and what it gathered before the pending tick."""

    obs: jax.Array
    action: jax.Array
    mask: jax.Array
    extras: Any
    ret: jax.Array  # f32: discounted reward of the option's ticks before the pending one
    discount: jax.Array  # f32: gamma^(those ticks)


@struct.dataclass
class RolloutCarry:
    """What the rollout carries from step to step and from chunk to chunk (batched worlds)."""

    obs: dict[str, jax.Array]
    world: Any
    tree_state: TreeState
    pending: dict[str, Pending]
    node_return: dict[str, jax.Array]  # f32 (N,) return so far of each running node-episode
    node_length: dict[str, jax.Array]
    mission_return: jax.Array  # f32 (N,) mission reward so far
    mission_length: jax.Array  # i32 (N,)
    options: dict[str, Option] = struct.field(default_factory=dict)  # option-credit nodes


@struct.dataclass
class NodeSteps:
    """A node's emitted transitions, time-major (T, N): `valid` where a transition exists."""

    transition: Transition
    valid: jax.Array
    extras: Any
    episode_done: jax.Array  # a valid transition that ended the node's episode
    episode_return: jax.Array  # the node-episode's return where episode_done, else 0
    episode_length: jax.Array


@struct.dataclass
class RolloutStats:
    """Per step (T, N): missions that ended, with their return and length."""

    mission_done: jax.Array
    mission_return: jax.Array
    mission_length: jax.Array
    obs_finite: dict[str, jax.Array]  # per floating observation key (T,): NaN-free in every world


def node_view(node: LearningNode, path: str, obs: Mapping[str, Any], state: TreeState
              ) -> tuple[jax.Array, jax.Array]:
    """A learning node's flat observation and action mask at `obs`, with the blackboard of
    `state` (what it would see if ticked first thing)."""
    return observe_node(node, obs, BlackboardView(state.blackboard, state.known, path))


@dataclass(frozen=True, eq=False)
class TreeRollout:
    """The rollout of `tree` (compiled with the learners' policies) in `env`, `num_worlds` at a
    time, `steps` ticks per chunk. `mission_reward` is summed per mission for the metrics."""

    tree: CompiledTree
    env: WorldEnv
    learners: Mapping[str, BoundLearner]
    num_worlds: int
    steps: int
    mission_reward: RewardFn | None = None

    def _node_index(self, name: str) -> int:
        for info in self.tree.learning_nodes:
            if info.name == name:
                return info.index
        raise KeyError(name)

    def _paths(self) -> dict[str, str]:
        return {info.name: info.path for info in self.tree.learning_nodes}

    def init(self, key: jax.Array, act_params: Any) -> RolloutCarry:
        """Fresh worlds, fresh tree states, nothing pending."""
        n = self.num_worlds
        obs, world = jax.vmap(self.env.reset)(jax.random.split(key, n))
        tree_state = jax.vmap(lambda _: self.tree.init())(jnp.arange(n))
        pending, options = {}, {}
        # shapes of each node's trace (extras included) from one abstract tick
        shapes = jax.eval_shape(
            lambda o, s, k: self.tree.tick(act_params, s, o, k).trace.learning,
            jax.tree.map(lambda x: x[0], obs), jax.tree.map(lambda x: x[0], tree_state),
            jax.random.key(0))
        for name in self.learners:
            lt = jax.tree.map(lambda s: jnp.zeros((n,) + s.shape, s.dtype), shapes[name])
            f = jnp.zeros((n,), bool)
            pending[name] = Pending(
                valid=f, obs=lt.obs, action=lt.action, mask=lt.mask, extras=lt.extras,
                reward=jnp.zeros((n,), jnp.float32), status=jnp.zeros((n,), STATUS_DTYPE),
                terminal=f, mission_terminated=f, mission_truncated=f, final_obs=lt.obs,
                final_mask=lt.mask)
            if self.learners[name].learner.credit == "option":
                options[name] = Option(lt.obs, lt.action, lt.mask, lt.extras,
                                       jnp.zeros((n,), jnp.float32), jnp.ones((n,), jnp.float32))
        zeros_f = {name: jnp.zeros((n,), jnp.float32) for name in self.learners}
        zeros_i = {name: jnp.zeros((n,), jnp.int32) for name in self.learners}
        return RolloutCarry(obs, world, tree_state, pending, zeros_f, zeros_i,
                            jnp.zeros((n,), jnp.float32), jnp.zeros((n,), jnp.int32), options)

    def run(self, act_params: Any, carry: RolloutCarry, pool: Pool, key: jax.Array
            ) -> tuple[RolloutCarry, dict[str, NodeSteps], RolloutStats]:
        """`steps` scan steps; returns the carry, each node's (T, N) steps and mission stats."""
        return jax.lax.scan(lambda c, k: self.step(act_params, c, pool, k), carry,
                            jax.random.split(key, self.steps))

    def step(self, act_params: Any, carry: RolloutCarry, pool: Pool, key: jax.Array):
        """One scan step: tick, finish the previous tick's transitions, step, reward, reset."""
        n = self.num_worlds
        k_tick, k_step, k_reset = jax.random.split(key, 3)
        tick = jax.vmap(self.tree.tick, in_axes=(None, 0, 0, 0))
        out = tick(act_params, carry.tree_state, carry.obs, jax.random.split(k_tick, n))
        next_obs, world, _, terminated, truncated, _ = jax.vmap(self.env.step)(
            jax.random.split(k_step, n), carry.world, out.command)
        mission_end = terminated | truncated

        paths = self._paths()
        emitted, pending, node_return, node_length, options = {}, {}, {}, {}, {}
        for name, learner in self.learners.items():
            lt = out.trace.learning[name]
            p = carry.pending[name]
            steps, ret, length = self._finish(learner, p, lt, carry.node_return[name],
                                              carry.node_length[name])
            if name in carry.options:
                steps, options[name] = self._finish_option(learner, p, lt, steps,
                                                           carry.options[name])
            emitted[name] = steps
            status = out.trace.status[:, self._node_index(name)]
            node_trace = NodeTrace(lt.ticked, status, lt.action, out.trace)
            spec = learner.learner
            reward = jax.vmap(spec.reward)(carry.obs, next_obs, node_trace).astype(jnp.float32)
            if spec.terminal is None:
                term = jnp.zeros((n,), bool)
            else:
                term = jax.vmap(spec.terminal)(carry.obs, next_obs, node_trace).astype(bool)
            final_obs, final_mask = jax.vmap(
                lambda o, s, node=learner.node, path=paths[name]: node_view(node, path, o, s)
            )(next_obs, out.state)
            pending[name] = Pending(
                valid=lt.ticked & can_act(lt.mask, learner.nvec), obs=lt.obs, action=lt.action,
                mask=lt.mask, extras=lt.extras, reward=reward, status=status, terminal=term,
                mission_terminated=terminated, mission_truncated=truncated,
                final_obs=final_obs, final_mask=final_mask)
            node_return[name], node_length[name] = ret, length

        if self.mission_reward is None:
            m_reward = jnp.zeros((n,), jnp.float32)
        else:
            root = NodeTrace(jnp.ones((n,), bool), out.status, jnp.zeros((n,), jnp.int32),
                             out.trace)
            m_reward = jax.vmap(self.mission_reward)(carry.obs, next_obs, root)
        m_return = carry.mission_return + m_reward
        m_length = carry.mission_length + 1
        obs_finite = {k: ~jnp.isnan(v).any() for k, v in next_obs.items()
                      if jnp.issubdtype(v.dtype, jnp.inexact)}
        stats = RolloutStats(mission_end, jnp.where(mission_end, m_return, 0.0),
                             jnp.where(mission_end, m_length, 0), obs_finite)

        obs, world = self.env.reset_done(k_reset, pool, next_obs, world, mission_end)
        fresh = self.tree.init()
        tree_state = jax.tree.map(
            lambda f, s: jnp.where(mission_end.reshape((n,) + (1,) * (s.ndim - 1)), f, s),
            fresh, out.state)
        carry = RolloutCarry(
            obs, world, tree_state, pending, node_return, node_length,
            jnp.where(mission_end, 0.0, m_return), jnp.where(mission_end, 0, m_length), options)
        return carry, (emitted, stats)

    def _finish(self, learner: BoundLearner, p: Pending, lt: Any, ret: jax.Array,
                length: jax.Array) -> tuple[NodeSteps, jax.Array, jax.Array]:
        """Complete the pending transitions of the previous tick with this tick's trace."""
        spec = learner.learner
        mission_end = p.mission_terminated | p.mission_truncated
        acting = lt.ticked & can_act(lt.mask, learner.nvec)
        not_ticked = ~mission_end & ~p.terminal & ~acting
        trunc_mission = p.mission_truncated & ~p.mission_terminated
        terminated = p.terminal | p.mission_terminated
        truncated = jnp.zeros_like(terminated)
        if spec.time_limit_bootstraps:
            truncated = truncated | (trunc_mission & ~terminated)
        else:
            terminated = terminated | trunc_mission
        if spec.not_ticked == "terminal":
            terminated = terminated | not_ticked
        else:
            truncated = truncated | (not_ticked & ~terminated)
        next_obs = jnp.where(mission_end[:, None], p.final_obs, lt.obs)
        next_mask = jnp.where(mission_end[:, None], p.final_mask, lt.mask)
        transition = Transition(p.obs, p.action, p.reward, terminated, truncated, next_obs,
                                p.mask, next_mask)
        done = p.valid & (terminated | truncated)
        ret = ret + jnp.where(p.valid, p.reward, 0.0)
        length = length + p.valid.astype(jnp.int32)
        steps = NodeSteps(transition, p.valid, p.extras, done, jnp.where(done, ret, 0.0),
                          jnp.where(done, length, 0))
        return steps, jnp.where(done, 0.0, ret), jnp.where(done, 0, length)

    def _finish_option(self, learner: BoundLearner, p: Pending, lt: Any, steps: NodeSteps,
                       option: Option) -> tuple[NodeSteps, Option]:
        """Option credit: the previous tick either continues the running option (nothing
        emitted) or ends it, emitting one transition from the option's first tick with the
        discounted reward of its k ticks and discount gamma^k (the flags of `_finish`)."""
        gamma = jnp.float32(learner.config.gamma)
        mission_end = p.mission_terminated | p.mission_truncated
        acting = lt.ticked & can_act(lt.mask, learner.nvec)
        same = lt.action == p.action
        if same.ndim > 1:
            same = same.all(axis=-1)
        cont = (p.valid & (p.status == RUNNING) & ~mission_end & ~p.terminal & acting & same)
        ret = option.ret + option.discount * p.reward
        discount = option.discount * gamma
        tr = steps.transition
        transition = tr.replace(obs=option.obs, action=option.action, mask=option.mask,
                                reward=ret, discount=discount)
        emit = p.valid & ~cont
        steps = steps.replace(transition=transition, valid=emit, extras=option.extras,
                              episode_done=steps.episode_done & emit)

        def keep(new, old):
            c = cont.reshape(cont.shape + (1,) * (jnp.ndim(new) - 1))
            return jnp.where(c, old, new)

        started = Option(lt.obs, lt.action, lt.mask, lt.extras, jnp.zeros_like(ret),
                         jnp.ones_like(discount))
        running = Option(option.obs, option.action, option.mask, option.extras, ret, discount)
        return steps, jax.tree.map(keep, started, running)


__all__ = ["NodeSteps", "Pending", "RolloutCarry", "RolloutStats", "TreeRollout", "can_act",
           "node_view"]

"""Tiny worlds and trees whose right answers are known, to check training through a tree fast.

`side_world`: each tick the target is on a random side (`obs["side"]`: -1 left, +1 right;
`obs["zone"]`: a second random bit that some trees route on); the command `move` (-1, 0, +1)
scores `obs["hit"]` (+1 matching side, -1 wrong, 0 no move) in the next observation. Missions
last `length` ticks (truncated at the time limit). A node that reads the condition `target
right?` and moves that way earns +1 per tick; a random node earns 0 on average.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxbt import SUCCESS, Action, Condition, Fallback, LearningAction, Node, Sequence, act
from train.envs.worlds import FunctionalWorlds
from train.nodes.rewards import NodeTrace


def _obs(key: jax.Array, t: jax.Array, hit: jax.Array) -> dict[str, jax.Array]:
    k_side, k_zone = jax.random.split(key)
    side = jnp.where(jax.random.bernoulli(k_side), 1, -1).astype(jnp.int32)
    return {"side": side, "zone": jax.random.bernoulli(k_zone), "t": t.astype(jnp.int32),
            "hit": hit.astype(jnp.float32)}


def side_world(length: int = 8, end_on_miss: bool = False) -> FunctionalWorlds:
    """The side-choosing world (see the module docstring); state = (key, current obs).
    `end_on_miss`: a move to the wrong side ends the mission (terminated)."""

    def reset(key):
        k_obs, k_next = jax.random.split(key)
        obs = _obs(k_obs, jnp.zeros((), jnp.int32), jnp.zeros(()))
        return obs, (k_next, obs)

    def step(key, state, command):
        del key
        k, obs = state
        k_obs, k_next = jax.random.split(k)
        move = jnp.asarray(command["move"], jnp.int32)
        hit = jnp.where(move == 0, 0.0, jnp.where(move == obs["side"], 1.0, -1.0))
        t = obs["t"] + 1
        nxt = _obs(k_obs, t, hit)
        terminated = jnp.asarray(end_on_miss) & (hit < 0)
        return nxt, (k_next, nxt), terminated, ~terminated & (t >= length)

    return FunctionalWorlds(reset, step, {"move": jnp.zeros((), jnp.int32)}, time_limit=length)


def hit_reward(obs, next_obs, node: NodeTrace) -> jax.Array:
    """+1 for a move to the target's side, -1 for the wrong side (side_world)."""
    del obs, node
    return next_obs["hit"]


def target_right() -> Condition:
    return Condition("target right?", lambda obs, bb: obs["side"] > 0)


def side_actions() -> tuple[Action, Action]:
    return (Action("move left", lambda obs, bb: act(SUCCESS, move=-1)),
            Action("move right", lambda obs, bb: act(SUCCESS, move=1)))


def side_node(name: str = "Side", masks=None) -> LearningAction:
    """A learning action node choosing left/right from the condition `target right?`."""
    return LearningAction(name, side_actions(), observation=(target_right(),), masks=masks)


def side_tree(name: str = "Side") -> Node:
    """`->[ (always?), *Side ]`: the node is ticked every tick."""
    return Sequence([Condition("always?", lambda obs, bb: jnp.asarray(True)), side_node(name)])


def two_node_tree(first: str = "A", second: str = "B") -> Node:
    """`?[ ->[ (zone?), *A ], *B ]`: A acts where `zone` is set, B elsewhere (never both)."""
    zone = Condition("zone?", lambda obs, bb: obs["zone"])
    return Fallback([Sequence([zone, side_node(first)]), side_node(second)])


__all__ = ["hit_reward", "side_actions", "side_node", "side_tree", "side_world",
           "target_right", "two_node_tree"]

"""A stand-in for the simulator's fight observations: random dicts with every key the
Experiment 2/3 trees and Table 2's reward read, so tree tests need no world (compiles in
seconds)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

import sims
from train.envs.worlds import FunctionalWorlds

END_PROB = 0.1


def random_obs(key: jax.Array) -> dict[str, jax.Array]:
    """One random observation (unbatched)."""
    k = jax.random.split(key, 8)
    return {
        "enemy_close": jax.random.bernoulli(k[0], 0.8),
        "enemy_distance": jax.random.uniform(k[1], (), jnp.float32, 0.0, 8.0),
        "enemy_targeted": jax.random.bernoulli(k[2], 0.5),
        "enemy_type": jax.random.randint(k[3], (), 0, 3),
        "forward_state": jax.random.randint(k[4], (), -1, 2),
        "strafe_state": jax.random.randint(k[5], (), -1, 2),
        "blocked": jax.random.bernoulli(k[6], 0.3, (8,)),
        "health": jnp.asarray(20.0),
        "damage_dealt": jax.random.uniform(k[7], (), jnp.float32, 0.0, 1.0),
        "damage_taken": jnp.asarray(0.0),
        "enemy_killed": jnp.asarray(False),
        "agent_died": jnp.asarray(False),
    }


def batch_obs(key: jax.Array, n: int) -> dict[str, jax.Array]:
    return jax.vmap(random_obs)(jax.random.split(key, n))


def _reset(key):
    return random_obs(key), key


def _step(key, state, command):
    del command
    k_obs, k_end, k_next = jax.random.split(jax.random.fold_in(state, 1), 3)
    return random_obs(k_obs), k_next, jax.random.bernoulli(k_end, END_PROB), jnp.asarray(False)


def fake_fight_world() -> FunctionalWorlds:
    """Missions of random observations ending with probability END_PROB per tick."""
    return FunctionalWorlds(_reset, _step, sims.commands.noop(), time_limit=64)

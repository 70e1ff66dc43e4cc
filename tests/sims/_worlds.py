"""Shared pieces of the sims tests: scenarios, random commands, compiled batched step/observe."""

from functools import cache

import jax
import jax.numpy as jnp
import numpy as np

import sims
from sims import commands
from sims import constants as const


@cache
def scenario(name, **overrides):
    """(params, static) of a scenario, built once per test session."""
    return sims.make_scenario(name, **overrides)


def random_command(key):
    """A random command exercising every field (house actions included)."""
    k = jax.random.split(key, 12)
    c = commands.noop()
    c["forward"] = jax.random.randint(k[0], (), -2, 2)
    c["strafe"] = jax.random.randint(k[1], (), -2, 2)
    c["attack"] = jax.random.randint(k[2], (), -2, 2)
    c["jump"] = jax.random.bernoulli(k[3], 0.2)
    c["slow"] = jax.random.bernoulli(k[4], 0.2)
    c["turn"] = jax.random.uniform(k[5], (), minval=-60, maxval=60)
    c["pitch"] = jax.random.uniform(k[6], (), minval=-40, maxval=40)
    c["look_at_enemy"] = jax.random.bernoulli(k[7], 0.2)
    c["turn_to_enemy"] = jax.random.bernoulli(k[8], 0.1)
    c["select"] = jax.random.randint(k[9], (), -1, const.N_ITEMS)
    c["craft"] = jax.random.randint(k[10], (), -1, const.N_RECIPES + 1)
    c["place"] = jax.random.bernoulli(k[11], 0.3)
    return c


@cache
def batched_step():
    """jit(vmap(step)) over worlds and commands (one compile per scenario shape)."""
    return jax.jit(jax.vmap(sims.step, in_axes=(0, 0, None)))


@cache
def batched_reset(static):
    return jax.jit(jax.vmap(lambda k, p: sims.reset(k, p, static), in_axes=(0, None)))


@cache
def random_rollout(static, steps):
    """jit of a `steps`-tick rollout under random commands, returning every intermediate world."""
    step = jax.vmap(sims.step, in_axes=(0, 0, None))

    def run(worlds, key, params):
        def body(w, k):
            cmds = jax.vmap(random_command)(jax.random.split(k, w.tick.shape[0]))
            w = step(w, cmds, params)
            return w, w

        return jax.lax.scan(body, worlds, jax.random.split(key, steps))

    return jax.jit(run)


def overlaps_solid(grid, pos, half_width, height, tol=1e-3):
    """Whether a box (feet centre `pos`) overlaps a solid block of `grid` (numpy brute force)."""
    X, Y, Z = grid.shape
    lo = np.asarray([pos[0] - half_width, pos[1], pos[2] - half_width]) + tol
    hi = np.asarray([pos[0] + half_width, pos[1] + height, pos[2] + half_width]) - tol
    solid = np.asarray(const.SOLID)
    for x in range(int(np.floor(lo[0])), int(np.floor(hi[0])) + 1):
        for y in range(int(np.floor(lo[1])), int(np.floor(hi[1])) + 1):
            for z in range(int(np.floor(lo[2])), int(np.floor(hi[2])) + 1):
                if not (0 <= x < X and 0 <= z < Z) or y < 0:
                    return True
                if y < Y and solid[grid[x, y, z]]:
                    return True
    return False


def one(worlds, i):
    """World i of a batch."""
    return jax.tree.map(lambda a: a[i], worlds)


def stack(worlds):
    return jax.tree.map(lambda *a: jnp.stack(a), *worlds)

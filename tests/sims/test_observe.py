"""Observation keys/dtypes per docs/interfaces.md, and the windows against brute-force reads."""

import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _worlds import batched_reset, random_rollout, scenario

import sims
from sims import constants as const
from sims.grid import block_at

INTERFACES = Path(__file__).resolve().parents[2] / "docs" / "interfaces.md"


def test_observation_has_exactly_the_documented_keys_shapes_and_dtypes():
    doc = INTERFACES.read_text()
    section = doc[doc.index("## Observation dict") : doc.index("## Command dict")]
    documented = set()
    for row in re.findall(r"^\| (`[^|]+) \|", section, re.M):
        documented |= set(re.findall(r"`(\w+)`", row))
    params, static = scenario("skeleton_arena")
    obs = sims.observe(sims.reset(jax.random.key(0), params, static), params)
    assert set(obs) == documented == set(sims.OBS_KEYS)
    assert obs["blocked"].shape == (8,) and obs["blocked"].dtype == jnp.bool_
    assert obs["surroundings"].shape == (3, 4, 3) and obs["surroundings"].dtype == jnp.int32
    assert obs["inventory"].shape == (const.N_ITEMS,)
    for k in ("enemy_distance", "enemy_yaw", "health", "target_distance", "damage_dealt"):
        assert obs[k].shape == () and obs[k].dtype == jnp.float32


OBSERVE = jax.jit(jax.vmap(sims.observe, in_axes=(0, None)))


def test_surroundings_and_blocked_match_brute_force_reads():
    params, static = scenario("obstacle_arena", time_limit=10**6)
    # test_physics's rollout program (same scenario and shapes: one compile for both files)
    worlds = batched_reset(static)(jax.random.split(jax.random.key(4), 8), params)
    _, traj = random_rollout(static, 120)(worlds, jax.random.key(5), params)
    for t in (10, 30, 59):
        w = jax.tree.map(lambda a, t=t: a[t], traj)
        obs = OBSERVE(w, params)
        for b in range(8):
            grid = w.grid[b]
            pos = np.asarray(w.agent.pos[b])
            base = np.floor(pos + [0, 1e-3, 0]).astype(int)
            cells = (
                np.stack(
                    np.meshgrid(
                        np.arange(-1, 2), np.arange(-1, 3), np.arange(-1, 2), indexing="ij"
                    ),
                    -1,
                )
                + base
            )
            want = np.asarray(block_at(grid, jnp.asarray(cells)))
            np.testing.assert_array_equal(np.asarray(obs["surroundings"][b]), want)
            yaw = np.deg2rad(float(w.agent.yaw[b]))
            fwd, right = (
                np.array([-np.sin(yaw), np.cos(yaw)]),
                np.array([-np.cos(yaw), -np.sin(yaw)]),
            )
            comp = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]
            for i, (f, r) in enumerate(comp):
                d = f * fwd + r * right
                d /= np.linalg.norm(d)
                probe = np.floor([pos[0] + 0.6 * d[0], pos[1] + 1e-3, pos[2] + 0.6 * d[1]]).astype(
                    int
                )
                solid = bool(const.SOLID[int(block_at(grid, jnp.asarray(probe)))])
                assert bool(obs["blocked"][b, i]) == solid


def test_enemy_and_target_geometry():
    params, static = scenario("skeleton_arena", spawn_jitter=0.0)
    # jitted, not op by op: hundreds of one-op compiles cost more than the step's one
    w = jax.jit(sims.reset, static_argnums=2)(jax.random.key(0), params, static)
    w = jax.jit(sims.step)(w, sims.commands.target_enemy(), params)
    obs = jax.jit(sims.observe)(w, params)
    assert abs(float(obs["enemy_yaw"])) < 1.0 and abs(float(obs["enemy_pitch"])) < 1.0
    eye = np.asarray(w.agent.pos) + [0, const.AGENT_EYE, 0]
    centre = np.asarray(w.mobs.pos[0]) + [0, const.MOB_HEIGHT[0] / 2, 0]
    assert abs(float(obs["enemy_distance"]) - np.linalg.norm(centre - eye)) < 1e-4
    hp, hs = scenario("house_building")
    h = jax.jit(sims.reset, static_argnums=2)(jax.random.key(0), hp, hs)
    ho = jax.jit(sims.observe)(h, hp)
    first = np.asarray(hs.blueprint[0][:3]) + 0.5
    eye = np.asarray(h.agent.pos) + [0, const.AGENT_EYE, 0]
    assert abs(float(ho["target_distance"]) - np.linalg.norm(first - eye)) < 1e-4
    assert not bool(ho["enemy_alive"]) and float(ho["enemy_distance"]) == 100.0

"""The DDA eye ray and the ray/box test against brute-force references (dense sampling)."""

import jax
import jax.numpy as jnp
import numpy as np

from sims import constants as const
from sims.ray import cast, ray_box

SHAPE = (8, 6, 8)
REACH = 3.5
N = 96


def _world(seed):
    rng = np.random.default_rng(seed)
    grid = np.where(rng.random(SHAPE) < 0.15, rng.integers(1, 9, SHAPE), 0).astype(np.int8)
    origins = rng.uniform([1, 1, 1], [7, 5, 7], (N, 3)).astype(np.float32)
    dirs = rng.normal(size=(N, 3)).astype(np.float32)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return grid, origins, dirs


CAST = jax.jit(
    jax.vmap(lambda g, o, d: cast(g, o, d, REACH, const.RAY_STEPS), in_axes=(None, 0, 0))
)


def _reference(grid, origin, direction):
    """First non-air cell (outside: WALL at sides/below, AIR above) along densely sampled points."""
    start = np.floor(origin).astype(int)
    ts = np.arange(0.0, REACH, 2e-4)
    prev = start
    for t in ts:
        cell = np.floor(origin + t * direction).astype(int)
        if (cell == prev).all():
            continue
        x, y, z = cell
        inside = 0 <= x < SHAPE[0] and 0 <= y < SHAPE[1] and 0 <= z < SHAPE[2]
        block = grid[x, y, z] if inside else (0 if y >= SHAPE[1] else const.Block.WALL)
        changed = np.nonzero(cell != prev)[0]
        prev = cell
        if block != 0:
            return cell, t, changed
    return None, np.inf, None


def test_cast_matches_dense_sampling():
    checked = 0
    for seed in range(3):
        grid, origins, dirs = _world(seed)
        grid[tuple(np.floor(origins).astype(int).T)] = 0  # the eye's own cell is never tested
        hit = CAST(jnp.asarray(grid), jnp.asarray(origins), jnp.asarray(dirs))
        for i in range(N):
            cell, t, changed = _reference(grid, origins[i], dirs[i])
            if cell is None:
                assert not bool(hit.hit[i]) or float(hit.distance[i]) > REACH - 1e-3
                continue
            if len(changed) != 1 or abs(t - REACH) < 1e-3:
                continue  # the ray passes a cell edge or corner: the sampling cannot tell
            assert bool(hit.hit[i])
            np.testing.assert_array_equal(np.asarray(hit.cell[i]), cell)
            assert abs(float(hit.distance[i]) - t) < 1e-3
            axis = changed[0]
            face = 1 + 2 * axis + (dirs[i][axis] < 0)
            assert int(hit.face[i]) == face
            normal = np.asarray(const.FACE_NORMALS[face])
            assert np.dot(normal, dirs[i]) < 0  # the face looks back toward the eye
            checked += 1
    assert checked > 50


def test_ray_box_matches_dense_sampling():
    rng = np.random.default_rng(7)
    lo = np.asarray([2.0, 1.0, 2.0], np.float32)
    hi = lo + np.asarray([0.6, 1.9, 0.6], np.float32)
    origins = rng.uniform(0, 5, (200, 3)).astype(np.float32)
    targets = rng.uniform(lo - 1, hi + 1, (200, 3)).astype(np.float32)
    dirs = (targets - origins) / np.linalg.norm(targets - origins, axis=1, keepdims=True)
    got = np.asarray(jax.vmap(ray_box, in_axes=(0, 0, None, None))(origins, dirs, lo, hi))
    ts = np.arange(0.0, 10.0, 1e-3)
    for i in range(200):
        pts = origins[i] + ts[:, None] * dirs[i]
        inside = np.all((pts >= lo) & (pts <= hi), axis=1)
        if inside.any():
            assert abs(got[i] - ts[np.argmax(inside)]) < 2e-3
        else:
            assert got[i] == np.inf or got[i] > 9.99

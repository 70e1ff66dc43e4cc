"""Rendering: map/first-person images checked against pixel-level expectations and a brute-force
ray marcher; GIFs read back."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image

import sims
from sims import constants, render
from sims.constants import Block


@pytest.fixture(scope="module")
def world() -> sims.World:
    params, static = sims.make_scenario("skeleton_arena")
    return jax.jit(lambda k: sims.reset(k, params, static))(jax.random.key(3))


def _flat_world(world: sims.World, pos=(12.5, 1.0, 6.5), yaw=0.0, pitch=0.0) -> sims.World:
    """The world with a grass floor only, the agent at `pos` looking along yaw/pitch, no mob."""
    grid = np.zeros(world.grid.shape, np.int8)
    grid[:, 0, :] = Block.GRASS
    agent = world.agent.replace(pos=jnp.asarray(pos, jnp.float32), yaw=jnp.float32(yaw),
                                pitch=jnp.float32(pitch))
    mobs = world.mobs.replace(alive=jnp.zeros_like(world.mobs.alive))
    return sims.with_grid(world, grid).replace(agent=agent, mobs=mobs)


def test_top_blocks_match_a_column_loop():
    rng = np.random.default_rng(0)
    grid = rng.choice([0, 0, 0, 1, 3, 4], size=(5, 6, 7)).astype(np.int8)
    ids, height = render.top_blocks(grid)
    for x in range(5):
        for z in range(7):
            ys = [y for y in range(6) if grid[x, y, z] != 0]
            assert height[x, z] == (max(ys) if ys else -1)
            assert ids[x, z] == (grid[x, max(ys), z] if ys else 0)


def test_map_shape_dtype_and_agent_pixel(world):
    scale = 6
    img = render.map_image(world, scale=scale)
    X, _, Z = world.grid.shape
    assert img.shape == (Z * scale, X * scale, 3) and img.dtype == np.uint8
    x, _, z = np.asarray(world.agent.pos)
    assert (img[int(z * scale), int(x * scale)] == render.AGENT_COLOUR).all()
    mx, _, mz = np.asarray(world.mobs.pos[0])
    mob_colour = render.MOB_COLOURS[int(world.mobs.kind[0])]
    assert (img[int(mz * scale), int(mx * scale)] == mob_colour).all()


def test_placed_block_changes_exactly_its_cell(world):
    scale = 4
    w = _flat_world(world)
    before = render.map_image(w, scale=scale)
    cx, cz = 3, 20  # far from the agent at (12.5, 6.5)
    Y = w.grid.shape[1]
    grid = np.asarray(w.grid).copy()
    grid[cx, Y - 1, cz] = Block.PLANKS
    after = render.map_image(sims.with_grid(w, grid), scale=scale)
    changed = np.any(before != after, axis=-1)
    expected = np.zeros_like(changed)
    expected[cz * scale:(cz + 1) * scale, cx * scale:(cx + 1) * scale] = True
    np.testing.assert_array_equal(changed, expected)
    # the top layer is shaded at full brightness: exactly the planks colour
    assert (after[cz * scale + 1, cx * scale + 1] == render.BLOCK_COLOURS[Block.PLANKS]).all()


def test_elevation_shows_the_nearest_block_from_a_section(world):
    scale = 2
    w = _flat_world(world)
    grid = np.asarray(w.grid).copy()
    grid[5, 3, 2] = Block.LOG  # in front of the section: cut away
    grid[5, 3, 10] = Block.PLANKS
    img = render.elevation_image(sims.with_grid(w, grid), scale=scale, start=4)
    Y = grid.shape[1]
    row, col = (Y - 1 - 3) * scale, 5 * scale
    shade = 1.0 - 0.5 * (10 - 4) / (grid.shape[2] - 4 - 1)
    expected = (render.BLOCK_COLOURS[Block.PLANKS] * shade).astype(np.uint8)
    np.testing.assert_array_equal(img[row, col], expected)
    assert (img[0, 0] == render.SKY_COLOUR).all()
    with pytest.raises(ValueError, match="start"):
        render.elevation_image(w, start=grid.shape[2])


def _reference_labels(grid: np.ndarray, eye: np.ndarray, h: int, w: int, fov: float,
                      max_distance: float) -> np.ndarray:
    """Brute force for yaw 0, pitch 0: sample each pixel's ray every 0.005 blocks and report the
    first sample inside a non-air cell (outside the sides/floor: WALL; above: AIR)."""
    half = np.tan(np.deg2rad(fov) / 2)
    u = (2 * (np.arange(w) + 0.5) / w - 1) * half * (w / h)
    v = (1 - 2 * (np.arange(h) + 0.5) / h) * half
    # yaw 0 looks +z; the camera's right is -x, its up +y
    d = np.stack(np.broadcast_arrays(-u[None, :], v[:, None], np.ones((h, w))), axis=-1)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    t = np.arange(0.0, max_distance, 0.005)
    pts = eye + d[:, :, None, :] * t[None, None, :, None]
    cells = np.floor(pts).astype(int)
    X, Y, Z = grid.shape
    x, y, z = cells[..., 0], cells[..., 1], cells[..., 2]
    inside = (x >= 0) & (x < X) & (y >= 0) & (y < Y) & (z >= 0) & (z < Z)
    ids = np.where(inside, grid[np.clip(x, 0, X - 1), np.clip(y, 0, Y - 1), np.clip(z, 0, Z - 1)],
                   np.where(y >= Y, 0, Block.WALL))
    hit = ids != 0
    first = np.argmax(hit, axis=-1)
    label = np.take_along_axis(ids, first[..., None], axis=-1)[..., 0]
    return np.where(hit.any(axis=-1), label, 0)


def test_first_person_wall_matches_brute_force(world):
    w = _flat_world(world, pos=(12.5, 1.0, 6.5))
    grid = np.asarray(w.grid).copy()
    grid[:, 1:, 9] = Block.STONE  # a wall 2.5 blocks ahead, across the whole arena
    w = sims.with_grid(w, grid)
    h, wd, fov, far = 24, 32, 70.0, 12.0
    label, dist, _ = render.first_person_labels(w, h, wd, fov, max_distance=far)
    eye = np.asarray(w.agent.pos) + np.array([0.0, constants.AGENT_EYE, 0.0])
    ref = _reference_labels(grid, eye, h, wd, fov, far)
    assert label.shape == (h, wd) and dist.shape == (h, wd)
    assert (label == ref).mean() > 0.97
    assert (label == Block.STONE).mean() > 0.5
    img = render.first_person_image(w, h, wd, fov, max_distance=far)
    assert img.shape == (h, wd, 3) and img.dtype == np.uint8
    centre = img[h // 2, wd // 2].astype(float)
    stone_on_z_face = render.BLOCK_COLOURS[Block.STONE] * 0.65  # z faces are shaded 0.65
    np.testing.assert_allclose(centre, stone_on_z_face, atol=4)
    assert dist[h // 2, wd // 2] == pytest.approx(9 - eye[2], abs=0.05)


def test_first_person_sees_a_mob_in_front(world):
    w = _flat_world(world, pos=(12.5, 1.0, 6.5))
    mobs = w.mobs.replace(alive=w.mobs.alive.at[0].set(True),
                          pos=w.mobs.pos.at[0].set(jnp.asarray([12.5, 1.0, 9.5])))
    label, _, _ = render.first_person_labels(w.replace(mobs=mobs), 24, 32)
    assert label[12, 16] == render.LABEL_MOB + int(w.mobs.kind[0])


def test_gif_of_a_stacked_episode(world, tmp_path):
    steps = [_flat_world(world, pos=(4.5 + 3 * i, 1.0, 6.5)) for i in range(3)]  # agent walks
    worlds = jax.tree.map(lambda *a: jnp.stack(a), *steps)
    frames = render.episode_frames(worlds, view="map", scale=3)
    path = render.save_gif(frames, tmp_path / "ep.gif", fps=5)
    with Image.open(path) as gif:
        assert gif.n_frames == 3
        assert gif.size == (frames[0].shape[1], frames[0].shape[0])


def test_batched_world_is_refused(world):
    batch = jax.tree.map(lambda a: a[None], world)
    with pytest.raises(ValueError, match="index the batch"):
        render.map_image(batch)

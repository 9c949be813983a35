"""Terrain Warp kernels on CPU: bilinear lookup, height scan, curriculum."""

import math

import numpy as np
import pytest
import warp as wp

from slr_warp.envs.terrain import HeightGrid, HeightScan, TerrainCurriculum
from slr_warp.kernels.terrain_height import SCAN_X, SCAN_Y, terrain_height_at

DEVICE = "cpu"


def bilinear_reference(heights, origin, scale, x, y):
    """Hand-written bilinear interpolation with edge clamping, one point at a time."""
    ny, nx = heights.shape
    fx = min(max((x - origin[0]) / scale, 0.0), nx - 1.0)
    fy = min(max((y - origin[1]) / scale, 0.0), ny - 1.0)
    i, j = min(int(math.floor(fx)), nx - 2), min(int(math.floor(fy)), ny - 2)
    tx, ty = fx - i, fy - j
    h = heights.astype(np.float64)
    return ((1 - tx) * (1 - ty) * h[j, i] + tx * (1 - ty) * h[j, i + 1]
            + (1 - tx) * ty * h[j + 1, i] + tx * ty * h[j + 1, i + 1])


@wp.kernel
def terrain_heights_kernel(heights: wp.array2d(dtype=wp.float32), origin_x: float, origin_y: float, inv_scale: float,
                           points: wp.array(dtype=wp.vec3), point_heights: wp.array(dtype=wp.float32)):
    k = wp.tid()
    point_heights[k] = terrain_height_at(heights, origin_x, origin_y, inv_scale, points[k][0], points[k][1])


def heights_under(grid, points):
    """Terrain heights [m] under (P, 3) points, one ``terrain_height_at`` each."""
    out = wp.zeros(len(points), dtype=wp.float32, device=DEVICE)
    wp.launch(terrain_heights_kernel, dim=len(points), inputs=[*grid.kernel_args(), wp.array(points, dtype=wp.vec3,
              device=DEVICE)], outputs=[out], device=DEVICE)
    return out.numpy()


def transforms(positions, yaws):
    """(N, 7) wp.transform array: position, quaternion (x, y, z, w) of a rotation about z."""
    q = np.zeros((len(yaws), 4), np.float32)
    q[:, 2], q[:, 3] = np.sin(np.asarray(yaws) / 2), np.cos(np.asarray(yaws) / 2)
    return wp.array(np.concatenate([np.asarray(positions, np.float32), q], axis=1), dtype=wp.transform, device=DEVICE)


def test_lookup_matches_numpy_bilinear():
    rng = np.random.default_rng(3)
    heights = rng.uniform(-0.5, 0.5, size=(7, 11)).astype(np.float32)  # asymmetric: 7 rows (y), 11 columns (x)
    origin, scale = (-1.3, 2.1), 0.25
    grid = HeightGrid(heights, origin, scale, device=DEVICE)
    points = np.zeros((400, 3), np.float32)
    points[:, 0] = rng.uniform(origin[0] - 1.0, origin[0] + 10 * scale + 1.0, 400)  # some beyond each edge
    points[:, 1] = rng.uniform(origin[1] - 1.0, origin[1] + 6 * scale + 1.0, 400)
    points[:, 2] = rng.uniform(-5, 5, 400)
    out = heights_under(grid, points)
    expected = [bilinear_reference(heights, origin, scale, float(x), float(y)) for x, y, _ in points]
    np.testing.assert_allclose(out, expected, atol=1e-5)
    # on the samples themselves the lookup returns the stored heights
    xs = origin[0] + scale * np.arange(11)
    ys = origin[1] + scale * np.arange(7)
    sample_points = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    sample_points = np.concatenate([sample_points, np.zeros((77, 1))], axis=1).astype(np.float32)
    got = heights_under(grid, sample_points)
    np.testing.assert_allclose(got, heights.ravel(), atol=1e-6)


def plane_grid(a, b, c, origin=(-5.0, -4.0), scale=0.1, shape=(81, 101)):
    ny, nx = shape
    xs = origin[0] + scale * np.arange(nx)
    ys = origin[1] + scale * np.arange(ny)
    heights = (a * xs[None, :] + b * ys[:, None] + c).astype(np.float32)
    return HeightGrid(heights, origin, scale, device=DEVICE)


def test_height_scan_on_a_plane_with_yaw():
    a, b, c = 0.2, -0.1, 0.3  # z = a x + b y + c: bilinear interpolation is exact on it
    grid = plane_grid(a, b, c)
    positions = np.array([[0.3, 0.2, 0.8], [-1.0, 1.5, 0.5], [2.0, -1.0, 1.0]])
    yaws = np.array([0.0, math.pi / 2, -0.7])
    scan = HeightScan(grid, env_count=3)
    assert scan.point_count == 17 * 11
    out = scan.update(transforms(positions, yaws)).numpy()
    assert out.shape == (3, 187)
    for env in range(3):
        cy, sy = math.cos(yaws[env]), math.sin(yaws[env])
        for k in (0, 10, 11, 93, 186):
            ox, oy = SCAN_X[k // 11], SCAN_Y[k % 11]
            x = positions[env, 0] + cy * ox - sy * oy
            y = positions[env, 1] + sy * ox + cy * oy
            assert out[env, k] == pytest.approx(a * x + b * y + c - positions[env, 2], abs=1e-5)


def test_height_scan_ignores_roll_and_pitch_and_uses_stride():
    grid = plane_grid(0.3, 0.0, 0.0)
    # body_q with 2 bodies per env; env bases are bodies 1 and 3
    poses = np.zeros((4, 7), np.float32)
    poses[:, 6] = 1.0
    poses[1, :3] = (1.0, 0.0, 0.5)
    poses[3, :3] = (1.0, 0.0, 0.5)
    roll = 0.4  # a roll about x keeps the heading
    poses[3, 3:] = (math.sin(roll / 2), 0.0, 0.0, math.cos(roll / 2))
    scan = HeightScan(grid, env_count=2, x_offsets=(0.5,), y_offsets=(0.0,), body_offset=1, body_stride=2)
    out = scan.update(wp.array(poses, dtype=wp.transform, device=DEVICE)).numpy()
    np.testing.assert_allclose(out[:, 0], [0.3 * 1.5 - 0.5] * 2, atol=1e-6)
    with pytest.raises(ValueError, match="body_q"):
        scan.update(wp.array(poses[:3], dtype=wp.transform, device=DEVICE))


def make_curriculum(env_count=6, levels=4, columns=3, seed=7, max_init_level=2):
    origins = np.zeros((levels, columns, 3), np.float32)
    origins[..., 0] = (np.arange(levels)[:, None] + 0.5) * 8.0
    origins[..., 1] = (np.arange(columns)[None, :] + 0.5) * 8.0
    origins[..., 2] = np.arange(levels)[:, None] * 0.1 + np.arange(columns)[None, :] * 0.01
    curriculum = TerrainCurriculum(origins, env_count, cell_size=8.0, episode_length_s=20.0,
                                   max_init_level=max_init_level, seed=seed, device=DEVICE)
    return curriculum, origins


def test_curriculum_initial_levels_columns_and_origins():
    curriculum, origins = make_curriculum(env_count=300, max_init_level=2)
    levels, columns = curriculum.levels.numpy(), curriculum.columns.numpy()
    assert set(levels.tolist()) == {0, 1, 2}
    np.testing.assert_array_equal(columns, np.repeat([0, 1, 2], 100))  # equal consecutive blocks
    np.testing.assert_allclose(curriculum.env_origins.numpy(), origins[levels, columns])
    assert curriculum.mean_level.numpy()[0] == pytest.approx(levels.mean(), abs=1e-5)
    again, _ = make_curriculum(env_count=300, max_init_level=2)
    np.testing.assert_array_equal(again.levels.numpy(), levels)
    capped, _ = make_curriculum(env_count=50, levels=2, max_init_level=5)
    assert capped.levels.numpy().max() <= 1


def set_levels(curriculum, origins, levels):
    curriculum.levels.assign(np.asarray(levels, np.int32))
    curriculum.env_origins.assign(origins[np.asarray(levels), curriculum.columns.numpy()])


def test_curriculum_moves_up_down_and_holds():
    curriculum, origins = make_curriculum(env_count=6)
    start = [1, 1, 1, 0, 2, 2]
    set_levels(curriculum, origins, start)
    start_origins = curriculum.env_origins.numpy().copy()
    walked = np.array([4.5, 1.0, 3.0, 0.5, 6.0, 3.0])  # distance from the spawn origin [m]
    speed = np.array([1.0, 1.0, 0.2, 1.0, 1.0, 1.0])  # |v_cmd_xy| [m/s]; half commanded distance = 10 speed
    directions = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    positions = start_origins.copy()
    positions[:, 0] += walked * np.cos(directions)
    positions[:, 1] += walked * np.sin(directions)
    commands = np.stack([speed * 0.6, speed * 0.8, np.full(6, 0.3)], axis=1).astype(np.float32)
    mask = np.array([True, True, True, True, True, False])
    curriculum.update(wp.array(mask, dtype=wp.bool, device=DEVICE), transforms(positions, np.zeros(6)),
                      wp.array(commands, dtype=wp.float32, device=DEVICE))
    # env 0: 4.5 > 4 -> up; env 1: 1 < 10 -> down; env 2: 3 > 0.2 * 20 * 0.5 = 2 and < 4 -> stays;
    # env 3: would go below 0 -> stays at 0; env 4: 6 > 4 -> up, although 6 < 10 (up wins);
    # env 5: not reset -> unchanged
    expected = [2, 0, 1, 0, 3, 2]
    np.testing.assert_array_equal(curriculum.levels.numpy(), expected)
    columns = curriculum.columns.numpy()
    np.testing.assert_allclose(curriculum.env_origins.numpy()[:5], origins[expected, columns][:5])
    np.testing.assert_allclose(curriculum.env_origins.numpy()[5], start_origins[5])
    assert curriculum.mean_level.numpy()[0] == pytest.approx(np.mean(expected))


def run_past_top(seed, env_count=64, levels=4):
    """Three resets of envs at the top level that walked 5 m: levels drawn after each."""
    curriculum, origins = make_curriculum(env_count=env_count, levels=levels, seed=seed)
    reset = wp.array(np.ones(env_count, bool), dtype=wp.bool, device=DEVICE)
    no_command = wp.zeros((env_count, 3), dtype=wp.float32, device=DEVICE)
    draws = []
    for _ in range(3):
        set_levels(curriculum, origins, np.full(env_count, levels - 1))
        walked = curriculum.env_origins.numpy() + np.array([5.0, 0.0, 0.0], np.float32)
        curriculum.update(reset, transforms(walked, np.zeros(env_count)), no_command)
        draws.append(curriculum.levels.numpy().copy())
    return curriculum, origins, np.array(draws)


def test_curriculum_sends_envs_past_the_top_to_random_levels():
    curriculum, origins, draws = run_past_top(seed=11)
    assert draws.min() >= 0 and draws.max() <= 3
    assert set(draws.ravel().tolist()) == {0, 1, 2, 3}  # every level is reachable
    assert not np.array_equal(draws[0], draws[1])  # the per-env state advances between resets
    columns = curriculum.columns.numpy()
    np.testing.assert_allclose(curriculum.env_origins.numpy(), origins[draws[-1], columns])
    _, _, again = run_past_top(seed=11)
    np.testing.assert_array_equal(again, draws)  # reproducible from the seed
    _, _, other = run_past_top(seed=12)
    assert not np.array_equal(other, draws)

"""Terrain generator: per-type formulas by level, layout, spawn table, determinism, mesh."""

import math
from dataclasses import replace

import numpy as np
import pytest

from slr_warp.terrains.config import (
    PRESETS,
    TERRAIN_TYPES,
    TerrainConfig,
    analysis_course,
    preset,
    rough_terrain,
    validate_config,
)
from slr_warp.terrains.generator import column_types, generate_terrain
from slr_warp.terrains.mesh import terrain_mesh

H = 0.1  # horizontal scale [m]


def single_type(name, levels=4, columns=1, vertical_scale=0.0, **changes):
    """A small grid of one type: 4 m cells (40 samples), 1 m platform, 1 m border."""
    settings = dict(level_count=levels, column_count=columns, cell_size=4.0, border_size=1.0,
                    platform_size=1.0, vertical_scale=vertical_scale, type_shares={name: 1.0})
    cfg = TerrainConfig(**{**settings, **changes})
    return cfg, generate_terrain(cfg)


def cell(terrain, cfg, level, column=0):
    """(n, n) heights of one cell, [j, i] with the cell corner at [0, 0]."""
    n = int(round(cfg.cell_size / H))
    b = int(round(cfg.border_size / H))
    return terrain.heights[b + column * n: b + (column + 1) * n, b + level * n: b + (level + 1) * n]


def centre_row_from_edge(block):
    """Heights along the row through the centre, from the -x edge (index 0) to the centre."""
    n = block.shape[0]
    return block[n // 2, : n // 2 + 1].astype(np.float64)


def test_grid_shape_and_placement():
    cfg, terrain = single_type("flat", levels=2, columns=3)
    # (2 border + 2 levels * 4 m) / 0.1 + 1 along x, (2 + 3 * 4) / 0.1 + 1 along y
    assert terrain.heights.shape == (141, 101)
    assert terrain.heights.dtype == np.float32
    assert terrain.origin_xy == pytest.approx((-1.0, -1.0))
    assert terrain.extent == pytest.approx((-1.0, -1.0, 9.0, 13.0))
    np.testing.assert_allclose(terrain.cell_origins[1, 2], [6.0, 10.0, 0.0])
    np.testing.assert_array_equal(terrain.cell_levels, [[0, 0, 0], [1, 1, 1]])
    np.testing.assert_allclose(terrain.cell_difficulties, [[0, 0, 0], [0.5, 0.5, 0.5]])


def test_default_columns_follow_cumulative_shares():
    names = [name for name, _ in column_types(rough_terrain())]
    expected = ["smooth_slope"] * 2 + ["rough_slope"] * 2 + ["stairs_up"] * 7 + ["stairs_down"] * 5 + ["discrete"] * 4
    assert names == expected
    signs = [sign for _, sign in column_types(rough_terrain())]
    assert signs[:2] == [-1.0, 1.0]  # first half of the smooth slope share is centre-low


@pytest.mark.parametrize("name, sign", [("stairs_down", 1.0), ("stairs_up", -1.0)])
def test_stairs_step_height_and_width_per_level(name, sign):
    cfg, terrain = single_type(name, levels=4)
    tread = 0.3  # 0.31 m rounded to whole 0.1 m samples
    step_count = math.floor((2.0 - 0.5) / tread + 1e-9)  # steps fitting between edge and platform
    for level in range(4):
        riser = 0.05 + 0.18 * level / 4
        row = centre_row_from_edge(cell(terrain, cfg, level))
        distance = np.arange(row.size) * H  # from the cell edge [m]
        expected = sign * riser * np.minimum(np.floor(distance / tread + 1e-9), step_count)
        np.testing.assert_allclose(row, expected, atol=1e-6)
        jumps = np.nonzero(np.abs(np.diff(row)) > 1e-9)[0]
        assert len(jumps) == step_count
        np.testing.assert_allclose(np.diff(row)[jumps], sign * riser, atol=1e-6)
        np.testing.assert_allclose(np.diff(jumps) * H, tread, atol=1e-9)


def test_stairs_risers_rounded_to_vertical_scale():
    cfg, terrain = single_type("stairs_down", levels=4, vertical_scale=0.005)
    for level in range(4):
        riser = round((0.05 + 0.18 * level / 4) / 0.005) * 0.005
        row = centre_row_from_edge(cell(terrain, cfg, level))
        steps = np.diff(row)[np.abs(np.diff(row)) > 1e-9]
        np.testing.assert_allclose(steps, riser, atol=1e-6)
    assert np.allclose(terrain.heights / 0.005, np.round(terrain.heights / 0.005), atol=1e-3)


def test_smooth_slope_grade_per_level():
    cfg, terrain = single_type("smooth_slope", levels=3, columns=2)
    for level in range(3):
        grade = 0.4 * level / 3
        for column, sign in ((0, -1.0), (1, 1.0)):
            block = cell(terrain, cfg, level, column)
            row = centre_row_from_edge(block)
            # rises at the grade from 0 on the edge to the platform edge 0.5 m from the centre
            np.testing.assert_allclose(row[:16], sign * grade * H * np.arange(16), atol=1e-6)
            np.testing.assert_allclose(row[15:], sign * grade * 1.5, atol=1e-6)
            platform = block[15:26, 15:26]
            np.testing.assert_allclose(platform, sign * grade * 1.5, atol=1e-6)
            assert np.all(block[0, :] == 0.0) and np.all(block[:, 0] == 0.0)


def test_rough_slope_is_slope_plus_bounded_noise():
    cfg, terrain = single_type("rough_slope", levels=3)
    for level in range(3):
        block = cell(terrain, cfg, level).astype(np.float64)
        n = block.shape[0]
        r = np.maximum(*np.meshgrid(np.abs(np.arange(n) - n // 2), np.abs(np.arange(n) - n // 2)))
        pyramid = 0.4 * level / 3 * H * np.minimum(n // 2 - r, 15)
        noise = block - pyramid
        assert np.all(np.abs(noise) <= 0.05 + 1e-6)
        assert noise.std() > 0.01


def test_discrete_obstacle_heights_per_level():
    cfg, terrain = single_type("discrete", levels=3, cell_size=8.0, platform_size=3.0, vertical_scale=0.005)
    for level in range(3):
        height = round((0.05 + 0.2 * level / 3) / 0.005) * 0.005
        half = round(0.5 * height / 0.005) * 0.005
        block = cell(terrain, cfg, level)
        values = set(np.unique(np.round(block.astype(np.float64), 4)).tolist())
        assert values <= {0.0, round(height, 4), -round(height, 4), round(half, 4), -round(half, 4)}
        assert np.abs(block).max() == pytest.approx(height, abs=1e-6)
        np.testing.assert_array_equal(block[25:56, 25:56], 0.0)  # 3 m platform around the centre


def test_stepping_stones_gaps_and_waves():
    cfg, terrain = single_type("stepping_stones", levels=2)
    hard = cell(terrain, cfg, 1)
    assert set(np.unique(np.round(hard.astype(np.float64), 4)).tolist()) == {0.0, -1.0}
    np.testing.assert_array_equal(hard[15:26, 15:26], 0.0)

    cfg, terrain = single_type("gaps", levels=2)
    row = centre_row_from_edge(cell(terrain, cfg, 1))  # gap width 1.0 * 0.5 = 0.5 m
    np.testing.assert_array_equal(row[:10], 0.0)
    np.testing.assert_array_equal(row[10:15], -1.0)
    np.testing.assert_array_equal(row[15:], 0.0)

    cfg, terrain = single_type("waves", levels=2)
    block = cell(terrain, cfg, 1).astype(np.float64)
    amplitude = 0.2 * 0.5
    assert np.abs(block).max() <= amplitude + 1e-6
    # two waves per 4 m cell: at (u, v) = (0.5, 0.5) m both sines peak; 1.5 m from the centre, ramped in fully
    assert block[5, 5] == pytest.approx(amplitude, abs=1e-6)
    np.testing.assert_array_equal(block[15:26, 15:26], 0.0)


def test_spawn_origins_are_cell_centres_at_platform_height():
    cfg, terrain = single_type("stairs_down", levels=3, columns=2)
    for level in range(3):
        for column in range(2):
            x, y, z = terrain.cell_origins[level, column]
            assert (x, y) == pytest.approx(((level + 0.5) * 4.0, (column + 0.5) * 4.0))
            ix = int(round((x - terrain.origin_xy[0]) / H))
            iy = int(round((y - terrain.origin_xy[1]) / H))
            assert z == terrain.heights[iy, ix]
            assert z == pytest.approx(5 * (0.05 + 0.18 * level / 3), abs=1e-6)  # 5 steps of 0.3 m fit


def test_deterministic_from_seed():
    cfg = TerrainConfig(level_count=2, column_count=3, cell_size=4.0, border_size=1.0, platform_size=1.0,
                        type_shares={"rough_slope": 0.5, "discrete": 0.5})
    first, again = generate_terrain(cfg), generate_terrain(cfg)
    np.testing.assert_array_equal(first.heights, again.heights)
    np.testing.assert_array_equal(first.cell_origins, again.cell_origins)
    other = generate_terrain(replace(cfg, seed=1))
    assert not np.array_equal(first.heights, other.heights)


def test_flat_preset_is_flat():
    cfg = preset("flat")
    cfg.level_count, cfg.column_count, cfg.border_size = 2, 2, 0.0
    terrain = generate_terrain(cfg)
    assert np.all(terrain.heights == 0.0)
    assert {TERRAIN_TYPES[k] for k in terrain.cell_types.ravel()} == {"flat"}


def test_analysis_course_profile():
    cfg = analysis_course()
    terrain = generate_terrain(cfg)
    assert terrain.segment_labels == ("start", "slope_up", "stairs_down", "flat", "stairs_up", "end")
    assert terrain.cell_origins.shape == (1, 1, 3)
    np.testing.assert_allclose(terrain.cell_origins[0, 0], [1.0, 0.0, 0.0])
    row = terrain.heights[terrain.heights.shape[0] // 2].astype(np.float64)
    assert np.all(terrain.heights == row[None, :])  # the profile is extruded along y

    def height(x):
        return row[int(round((x - terrain.origin_xy[0]) / H))]

    bounds = dict(zip(terrain.segment_labels, terrain.segment_bounds))
    start, end = bounds["slope_up"]
    assert height(start) == pytest.approx(0.0) and height(end) == pytest.approx(1.2, abs=1e-6)
    assert (height(start + 4.0) - height(start)) / 4.0 == pytest.approx(0.15, abs=1e-5)
    start, end = bounds["stairs_down"]
    drops = np.diff([height(start + k * 0.1) for k in range(0, 37)])
    assert np.count_nonzero(np.abs(drops) > 1e-6) == 12
    np.testing.assert_allclose(drops[np.abs(drops) > 1e-6], -0.1, atol=1e-5)
    start, end = bounds["flat"]
    assert all(height(start + 0.1 * k) == pytest.approx(0.0, abs=1e-6) for k in range(61))
    start, end = bounds["stairs_up"]
    assert height(end) == pytest.approx(1.2, abs=1e-6)
    rises = np.diff([height(start + k * 0.1) for k in range(0, 37)])
    np.testing.assert_allclose(rises[np.abs(rises) > 1e-6], 0.1, atol=1e-5)


@pytest.mark.parametrize("changes, message", [
    ({"type_shares": {"lava": 1.0}}, "unknown terrain type"),
    ({"type_shares": {"flat": 0.5}}, "sum to 1"),
    ({"type_shares": {"flat": 1.5, "stairs_up": -0.5}}, ">= 0"),
    ({"horizontal_scale": 0.0}, "positive"),
    ({"cell_size": 8.05}, "even integer"),
    ({"border_size": 0.25}, "multiple"),
])
def test_invalid_configs_raise(changes, message):
    with pytest.raises(ValueError, match=message):
        validate_config(TerrainConfig(**changes))


def test_presets_are_valid():
    for name in PRESETS:
        validate_config(preset(name))


def test_mesh_matches_grid():
    cfg, terrain = single_type("stairs_up", levels=2, columns=1)
    mesh = terrain_mesh(terrain)
    ny, nx = terrain.heights.shape
    assert mesh.vertices.shape == (ny * nx, 3)
    assert mesh.faces.shape == (2 * (ny - 1) * (nx - 1), 3)
    np.testing.assert_array_equal(mesh.vertices[:, 2].astype(np.float32), terrain.heights.ravel())
    assert mesh.vertices[nx + 1, 0] == pytest.approx(terrain.origin_xy[0] + H)
    assert mesh.vertices[nx + 1, 1] == pytest.approx(terrain.origin_xy[1] + H)
    assert np.all(mesh.face_normals[:, 2] > 0.0)

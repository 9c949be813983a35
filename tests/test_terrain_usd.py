"""USD writer/reader round trip, foreign files, mesh/preview export and the slr-terrain CLI."""

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdPhysics

from slr_warp.terrains.cli import main
from slr_warp.terrains.config import TerrainConfig, analysis_course
from slr_warp.terrains.generator import generate_terrain
from slr_warp.terrains.mesh import export_mesh, save_preview
from slr_warp.terrains.usd_io import TerrainFileError, read_terrain_usd, write_terrain_usd


@pytest.fixture(scope="module")
def terrain():
    cfg = TerrainConfig(level_count=2, column_count=3, cell_size=4.0, border_size=1.0, platform_size=1.0,
                        type_shares={"rough_slope": 0.3, "stairs_up": 0.3, "discrete": 0.4})
    return generate_terrain(cfg)


def assert_same_terrain(loaded, terrain):
    np.testing.assert_array_equal(loaded.heights, terrain.heights)
    assert loaded.heights.dtype == np.float32
    assert loaded.origin_xy == terrain.origin_xy
    assert loaded.horizontal_scale == terrain.horizontal_scale
    assert loaded.cell_size == terrain.cell_size
    np.testing.assert_array_equal(loaded.cell_origins, terrain.cell_origins)
    np.testing.assert_array_equal(loaded.cell_levels, terrain.cell_levels)
    np.testing.assert_array_equal(loaded.cell_types, terrain.cell_types)
    assert loaded.segment_labels == terrain.segment_labels
    np.testing.assert_array_equal(loaded.segment_bounds, terrain.segment_bounds)


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_usd_round_trip_is_exact(tmp_path, terrain, suffix):
    path = write_terrain_usd(terrain, tmp_path / f"terrain{suffix}")
    assert_same_terrain(read_terrain_usd(path), terrain)


def test_usd_stage_contents(tmp_path, terrain):
    path = write_terrain_usd(terrain, tmp_path / "terrain.usda")
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    ny, nx = terrain.heights.shape  # (141, 101): 1 m border around 2 x 3 cells of 4 m
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Terrain/Ground"))
    points = np.array(mesh.GetPointsAttr().Get())
    assert points.shape == (141 * 101, 3) == (ny * nx, 3)
    assert len(mesh.GetFaceVertexCountsAttr().Get()) == 2 * 140 * 100
    lo, hi = np.array(mesh.GetExtentAttr().Get())
    np.testing.assert_allclose(lo[:2], [-1.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(hi[:2], [9.0, 13.0], atol=1e-5)
    np.testing.assert_allclose([lo[2], hi[2]], [terrain.heights.min(), terrain.heights.max()])
    prim = mesh.GetPrim()
    assert prim.HasAPI(UsdPhysics.CollisionAPI) and prim.HasAPI(UsdPhysics.MeshCollisionAPI)
    assert UsdPhysics.MeshCollisionAPI(prim).GetApproximationAttr().Get() == UsdPhysics.Tokens.none
    spawns = [p for p in stage.GetPrimAtPath("/Terrain/Spawns").GetChildren()]
    assert len(spawns) == 6
    spawn = stage.GetPrimAtPath("/Terrain/Spawns/cell_1_2")
    assert spawn.GetAttribute("slr:terrain:level").Get() == 1
    assert spawn.GetAttribute("slr:terrain:type").Get() == "discrete"
    assert spawn.GetAttribute("slr:terrain:difficulty").Get() == pytest.approx(0.5)
    translate = UsdGeom.Xformable(spawn).ComputeLocalToWorldTransform(Usd.TimeCode.Default()).ExtractTranslation()
    np.testing.assert_allclose(list(translate), [6.0, 10.0, terrain.cell_origins[1, 2, 2]], atol=1e-6)


def test_course_round_trip(tmp_path):
    course = generate_terrain(analysis_course())
    assert_same_terrain(read_terrain_usd(write_terrain_usd(course, tmp_path / "course.usdc")), course)


def test_foreign_and_broken_files_raise_clear_errors(tmp_path):
    stage = Usd.Stage.CreateNew(str(tmp_path / "cube.usda"))
    UsdGeom.Cube.Define(stage, "/Cube")
    stage.Save()
    with pytest.raises(TerrainFileError, match="not a slr_warp terrain.*slr-terrain"):
        read_terrain_usd(tmp_path / "cube.usda")
    (tmp_path / "garbage.usda").write_text("this is not usd {")
    with pytest.raises(TerrainFileError, match="cannot read"):
        read_terrain_usd(tmp_path / "garbage.usda")
    with pytest.raises(TerrainFileError, match="does not exist"):
        read_terrain_usd(tmp_path / "missing.usdc")
    assert issubclass(TerrainFileError, ValueError)


def test_damaged_terrain_file_names_what_is_missing(tmp_path, terrain):
    path = write_terrain_usd(terrain, tmp_path / "terrain.usda")
    stage = Usd.Stage.Open(str(path))
    stage.RemovePrim("/Terrain/Spawns/cell_0_1")
    stage.Save()
    with pytest.raises(TerrainFileError, match="cell_0_1"):
        read_terrain_usd(path)


def test_mesh_and_preview_files(tmp_path, terrain):
    import trimesh

    mesh = trimesh.load(export_mesh(terrain, tmp_path / "terrain.obj"), process=False)
    assert len(mesh.vertices) == terrain.heights.size
    assert save_preview(terrain, tmp_path / "terrain.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_writes_usd_mesh_and_preview(tmp_path, capsys):
    out = tmp_path / "small.usdc"
    code = main([str(out), "--levels", "2", "--columns", "3", "--cell-size", "4", "--platform-size", "1",
                 "--border", "1", "--types", "stairs_down=0.5,flat=0.5", "--seed", "3",
                 "--mesh", str(tmp_path / "small.ply"), "--preview", str(tmp_path / "small.png")])
    assert code == 0
    loaded = read_terrain_usd(out)
    expected = generate_terrain(TerrainConfig(level_count=2, column_count=3, cell_size=4.0, platform_size=1.0,
                                              border_size=1.0, type_shares={"stairs_down": 0.5, "flat": 0.5},
                                              seed=3))
    np.testing.assert_array_equal(loaded.heights, expected.heights)
    assert (tmp_path / "small.ply").stat().st_size > 0 and (tmp_path / "small.png").stat().st_size > 0
    assert "2 x 3 cells" in capsys.readouterr().out


def test_cli_analysis_preset(tmp_path):
    assert main([str(tmp_path / "course.usda"), "--preset", "analysis"]) == 0
    assert read_terrain_usd(tmp_path / "course.usda").segment_labels[1] == "slope_up"


@pytest.mark.parametrize("flags, message", [
    (["--types", "lava=1.0"], "unknown terrain type"),
    (["--types", "flat=0.5,stairs_up=0.4"], "sum to 1"),
    (["--types", "flat=1.5,stairs_up=-0.5"], ">= 0"),
    (["--types", "flat"], "NAME=SHARE"),
    (["--horizontal-scale", "0"], "positive"),
    (["--horizontal-scale", "-0.1"], "positive"),
    (["--cell-size", "-8"], "positive"),
    (["--vertical-scale", "-0.005"], ">= 0"),
    (["--preset", "analysis", "--levels", "3"], "grid presets"),
    (["--mesh", "out.fbx"], "--mesh"),
])
def test_cli_bad_flags_exit_2(tmp_path, capsys, flags, message):
    with pytest.raises(SystemExit) as exit_info:
        main([str(tmp_path / "t.usda"), *flags])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "t.usda").exists()


def test_cli_bad_output_extension_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([str(tmp_path / "t.json")])
    assert exit_info.value.code == 2
    assert ".usda" in capsys.readouterr().err


def test_nan_heights_are_refused_with_one_line_and_no_run_folder(tmp_path, terrain, capsys):
    import dataclasses

    from slr_warp.cli.train import main as train_main

    heights = terrain.heights.copy()
    heights[1, 2] = np.nan
    heights[3, 4] = np.inf
    path = write_terrain_usd(dataclasses.replace(terrain, heights=heights), tmp_path / "bad.usda")
    with pytest.raises(TerrainFileError, match="2 of .* heights are not finite"):
        read_terrain_usd(path)
    run = tmp_path / "runs" / "bad"
    code = train_main(["--device", "cpu", "--num-envs", "2", "--terrain", str(path), "--log-dir", str(run)])
    err = capsys.readouterr().err
    assert code == 2 and "heights are not finite" in err and len(err.strip().splitlines()) == 1
    assert not run.exists() and not (tmp_path / "runs").exists()

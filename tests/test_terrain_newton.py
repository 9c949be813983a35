"""The terrain as one global Newton heightfield: absolute heights, orientation, contact with SolverMuJoCo."""

import numpy as np
import pytest
import warp as wp

import newton
from slr_warp.terrains.config import TerrainConfig
from slr_warp.terrains.generator import Terrain, generate_terrain
from slr_warp.terrains.newton_terrain import add_terrain_heightfield, terrain_heightfield



def step_terrain():
    """A 4.0 m (x) by 2.0 m (y) grid at 0.1 m, placed with its corner at (-1.0, -0.5): a 0.3 m plateau
    for x >= 1.5 and a 0.15 m block for x < 0.4, y >= 1.0; zero elsewhere. Rows (y) != columns (x)."""
    heights = np.zeros((21, 41), np.float32)
    heights[:, 25:] = 0.3
    heights[15:, :15] = 0.15
    return Terrain(heights=heights, horizontal_scale=0.1, origin_xy=(-1.0, -0.5), cell_size=(4.0, 2.0),
                   cell_origins=np.zeros((1, 1, 3), np.float32), cell_levels=np.zeros((1, 1), np.int32),
                   cell_types=np.zeros((1, 1), np.int32))


def test_heightfield_keeps_absolute_heights():
    terrain = generate_terrain(TerrainConfig(level_count=2, column_count=2, cell_size=4.0, border_size=1.0,
                                             platform_size=1.0, type_shares={"stairs_up": 0.5, "discrete": 0.5}))
    heightfield, xform = terrain_heightfield(terrain)
    ny, nx = terrain.heights.shape
    assert (heightfield.nrow, heightfield.ncol) == (ny, nx)
    assert (heightfield.hx, heightfield.hy) == pytest.approx((0.5 * (nx - 1) * 0.1, 0.5 * (ny - 1) * 0.1))
    rebuilt = heightfield.min_z + heightfield.data * (heightfield.max_z - heightfield.min_z)
    np.testing.assert_allclose(rebuilt, terrain.heights, atol=2e-7)
    x0, y0, x1, y1 = terrain.extent
    assert tuple(xform.p) == pytest.approx((0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0))


def test_heightfield_is_global_and_refuses_world_context():
    builder = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
    builder.begin_world()
    with pytest.raises(ValueError, match="outside any world"):
        add_terrain_heightfield(builder, step_terrain())
    builder.end_world()
    shape = add_terrain_heightfield(builder, step_terrain())
    model = builder.finalize(device="cpu")
    assert model.shape_world.numpy()[shape] == -1
    assert model.shape_type.numpy()[shape] == int(newton.GeoType.HFIELD)


def test_spheres_rest_on_heightfield_with_mujoco():
    """One sphere (r = 0.1 m) per world, dropped from 0.6 m; they rest at ground + r."""
    drops = [  # (x, y) [m], expected resting z [m]
        ((2.5, 0.5), 0.4),    # on the 0.3 m plateau
        ((-0.5, 1.3), 0.25),  # on the 0.15 m block at +y: row 0 of the grid is at -y
        ((-0.5, -0.2), 0.1),  # same x, -y side: ground
        ((1.0, -0.2), 0.1),   # between the two: ground
    ]
    scene = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
    add_terrain_heightfield(scene, step_terrain())
    for (x, y), _ in drops:
        scene.begin_world()
        body = scene.add_body(xform=wp.transform(wp.vec3(x, y, 0.6), wp.quat_identity()))
        scene.add_shape_sphere(body, radius=0.1)
        scene.end_world()
    model = scene.finalize(device="cpu")
    solver = newton.solvers.SolverMuJoCo(model, njmax=40, nconmax=20)
    # MuJoCo hfield: nrow along y, ncol along x, size (hx, hy, z range, base thickness)
    assert (solver.mj_model.hfield_nrow[0], solver.mj_model.hfield_ncol[0]) == (21, 41)
    np.testing.assert_allclose(solver.mj_model.hfield_size[0], [2.0, 1.0, 0.3, 1.0], atol=1e-6)
    state, next_state, control = model.state(), model.state(), model.control()
    for _ in range(300):  # 1.5 s at 5 ms
        state.clear_forces()
        solver.step(state, next_state, control, None, 0.005)
        state, next_state = next_state, state
    rest = state.body_q.numpy()[:, :3]
    for (xy, z), position in zip(drops, rest):
        np.testing.assert_allclose(position[:2], xy, atol=1e-3)
        assert position[2] == pytest.approx(z, abs=0.01)

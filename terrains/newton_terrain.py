"""Put a generated terrain into a Newton scene as one global heightfield shape.

Newton's ``Heightfield(data, nrow, ncol, hx, hy)`` stores rows along y (row 0 at -hy) and
columns along x (column 0 at -hx), around the shape's transform: exactly the layout of
``Terrain.heights``, so the grid goes in untransposed. Newton normalises the data to [0, 1] and
keeps ``min_z``/``max_z`` from the data when they are not passed; passing them would rescale the
grid, so they are left out and absolute heights survive (to float32 rounding).
"""

from __future__ import annotations

import numpy as np

from .generator import Terrain

HFIELD_BASE_ATTRIBUTE = "mujoco:hfield_base"


def terrain_heightfield(terrain: Terrain):
    """The ``newton.Heightfield`` of ``terrain`` and the ``wp.transform`` that places it in the world."""
    import newton
    import warp as wp

    heights = np.ascontiguousarray(terrain.heights, dtype=np.float32)
    ny, nx = heights.shape
    hx = 0.5 * (nx - 1) * terrain.horizontal_scale
    hy = 0.5 * (ny - 1) * terrain.horizontal_scale
    heightfield = newton.Heightfield(data=heights, nrow=ny, ncol=nx, hx=hx, hy=hy)
    x0, y0 = terrain.origin_xy
    xform = wp.transform(wp.vec3(x0 + hx, y0 + hy, 0.0), wp.quat_identity())
    return heightfield, xform


def add_terrain_heightfield(builder, terrain: Terrain, *, cfg=None, base_thickness: float = 1.0,
                            label: str = "terrain") -> int:
    """Add ``terrain`` to ``builder`` as one global (world -1) heightfield shape; returns its index.

    Args:
        builder: a ``newton.ModelBuilder`` outside any ``begin_world()`` context. Call
            ``newton.solvers.SolverMuJoCo.register_custom_attributes(builder)`` first when the
            model will run with SolverMuJoCo.
        terrain: the generated or loaded terrain.
        cfg: ``ModelBuilder.ShapeConfig`` (friction, contact settings); the builder's default if None.
        base_thickness: MuJoCo hfield base [m], the solid below the lowest sample. Without it
            Newton leaves MuJoCo a 0.1 mm base, so a foot pressed that deep into the lowest point
            of the field could be pushed out through the bottom. Used only when the builder has
            the ``mujoco:hfield_base`` attribute (registered by SolverMuJoCo).
        label: shape label.
    """
    if builder.current_world != -1:
        raise ValueError(f"add the terrain outside any world context (current_world is {builder.current_world}); "
                         "global shapes collide with every world")
    if not base_thickness > 0.0:
        raise ValueError(f"base_thickness must be positive, got {base_thickness}")
    heightfield, xform = terrain_heightfield(terrain)
    custom = None
    if builder.has_custom_attribute(HFIELD_BASE_ATTRIBUTE):
        custom = {HFIELD_BASE_ATTRIBUTE: float(base_thickness)}
    return builder.add_shape_heightfield(xform=xform, heightfield=heightfield, cfg=cfg, label=label,
                                         custom_attributes=custom)

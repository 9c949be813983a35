"""The terrain-test tracks as the env's ground: a heightfield plus the box tracks' static boxes."""

from __future__ import annotations

import dataclasses

from slr_warp.envs.terrain import HeightfieldTerrain
from slr_warp.evaluation.terrain_suite import TestTerrain

__all__ = ["TrackGround"]


class TrackGround(HeightfieldTerrain):
    """A :class:`TestTerrain` as the ground of a ``Go2Env``, every env at its track (no curriculum).

    Height lookups (height scan, base and foot heights) read ``suite.terrain.heights``, the
    walking surface; the scene collides with the heightfield ``suite.collision_heights`` and
    ``suite.boxes``, global shapes (world -1) like the heightfield, with the builder's default
    shape settings (friction, contact gap) as it has.
    """

    def __init__(self, suite: TestTerrain):
        super().__init__(suite.terrain, curriculum=False)
        self.suite = suite

    def solid(self):
        """What the robots collide with: the heightfield's ``Terrain`` (flat under the box tracks)
        and the (B, 6) boxes, centre and half extents [m]."""
        return dataclasses.replace(self.terrain, heights=self.suite.collision_heights), self.suite.boxes

    def add_to_builder(self, builder) -> None:
        """Add the heightfield and one box shape per row of ``suite.boxes`` (outside any world)."""
        import warp as wp

        from slr_warp.terrains.newton_terrain import add_terrain_heightfield

        solid, boxes = self.solid()
        add_terrain_heightfield(builder, solid)
        for k, (x, y, z, hx, hy, hz) in enumerate(boxes.tolist()):
            builder.add_shape_box(-1, xform=wp.transform(wp.vec3(x, y, z), wp.quat_identity()),
                                  hx=hx, hy=hy, hz=hz, label=f"track_box_{k}")

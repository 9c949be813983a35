"""Terrain height lookup on the device: a ``@wp.func``, a batch kernel and the privileged height scan.

The grid is ``heights[iy, ix]`` [m] at world x = origin_x + ix * scale, y = origin_y + iy * scale
(the layout of ``slr_warp.terrains.Terrain``). Lookups interpolate bilinearly within a grid
square and clamp to the edge outside the grid. (The collision surface is the triangulated grid,
so on a non-planar square the two differ by at most the square's twist; they agree on every
sample and on planar squares.)
"""

from __future__ import annotations

import numpy as np
import warp as wp

# legged_gym measured_points_x / measured_points_y [m]: 17 x 11 = 187 points.
SCAN_X = tuple(round(-0.8 + 0.1 * k, 10) for k in range(17))
SCAN_Y = tuple(round(-0.5 + 0.1 * k, 10) for k in range(11))


@wp.func
def terrain_height_at(
    heights: wp.array2d(dtype=wp.float32),
    origin_x: float,
    origin_y: float,
    inv_scale: float,
    x: float,
    y: float,
) -> float:
    """Bilinear height [m] at world (x, y) [m]; ``inv_scale`` is 1 / horizontal scale [1/m]."""
    row_count = heights.shape[0]
    column_count = heights.shape[1]
    fx = wp.clamp((x - origin_x) * inv_scale, 0.0, float(column_count - 1))
    fy = wp.clamp((y - origin_y) * inv_scale, 0.0, float(row_count - 1))
    ix = wp.min(int(wp.floor(fx)), column_count - 2)
    iy = wp.min(int(wp.floor(fy)), row_count - 2)
    tx = fx - float(ix)
    ty = fy - float(iy)
    low = (1.0 - tx) * heights[iy, ix] + tx * heights[iy, ix + 1]
    high = (1.0 - tx) * heights[iy + 1, ix] + tx * heights[iy + 1, ix + 1]
    return (1.0 - ty) * low + ty * high


@wp.kernel
def terrain_heights_kernel(
    heights: wp.array2d(dtype=wp.float32),
    origin_x: float,
    origin_y: float,
    inv_scale: float,
    points: wp.array(dtype=wp.vec3),
    # outputs
    point_heights: wp.array(dtype=wp.float32),
):
    """point_heights[k] = terrain height [m] under points[k] (its z is ignored)."""
    k = wp.tid()
    p = points[k]
    point_heights[k] = terrain_height_at(heights, origin_x, origin_y, inv_scale, p[0], p[1])


@wp.kernel
def height_scan_kernel(
    heights: wp.array2d(dtype=wp.float32),
    origin_x: float,
    origin_y: float,
    inv_scale: float,
    body_q: wp.array(dtype=wp.transform),
    body_offset: int,
    body_stride: int,
    scan_offsets: wp.array(dtype=wp.vec2),
    # outputs
    scan_heights: wp.array2d(dtype=wp.float32),
):
    """scan_heights[env, k] = terrain height at the k-th scan point minus the base height [m].

    The base of env is body_q[body_offset + env * body_stride]; scan point k sits at the base xy
    plus scan_offsets[k] [m] rotated by the heading (yaw of the base x axis)."""
    env, k = wp.tid()
    pose = body_q[body_offset + env * body_stride]
    base = wp.transform_get_translation(pose)
    forward = wp.quat_rotate(wp.transform_get_rotation(pose), wp.vec3(1.0, 0.0, 0.0))
    yaw = wp.atan2(forward[1], forward[0])
    c = wp.cos(yaw)
    s = wp.sin(yaw)
    offset = scan_offsets[k]
    x = base[0] + c * offset[0] - s * offset[1]
    y = base[1] + s * offset[0] + c * offset[1]
    scan_heights[env, k] = terrain_height_at(heights, origin_x, origin_y, inv_scale, x, y) - base[2]


class HeightGrid:
    """A terrain height grid on a Warp device, with its placement.

    Attributes:
        heights: (ny, nx) float32 wp.array2d of heights [m].
        origin_x, origin_y: world position of heights[0, 0] [m].
        horizontal_scale: sample spacing [m].
    """

    def __init__(self, heights: np.ndarray, origin_xy: tuple[float, float], horizontal_scale: float,
                 device=None):
        heights = np.asarray(heights, dtype=np.float32)
        if heights.ndim != 2 or min(heights.shape) < 2:
            raise ValueError(f"heights must be a 2-D grid of at least 2 x 2 samples, got shape {heights.shape}")
        if not horizontal_scale > 0.0:
            raise ValueError(f"horizontal_scale must be positive, got {horizontal_scale}")
        self.heights = wp.array(heights, dtype=wp.float32, device=device)
        self.origin_x = float(origin_xy[0])
        self.origin_y = float(origin_xy[1])
        self.horizontal_scale = float(horizontal_scale)
        self.device = self.heights.device

    @classmethod
    def from_terrain(cls, terrain, device=None) -> "HeightGrid":
        """From a ``slr_warp.terrains.Terrain`` (or anything with heights, origin_xy, horizontal_scale)."""
        return cls(terrain.heights, terrain.origin_xy, terrain.horizontal_scale, device=device)

    def kernel_args(self) -> list:
        """The first four arguments of ``terrain_height_at`` and the kernels here."""
        return [self.heights, self.origin_x, self.origin_y, 1.0 / self.horizontal_scale]


class HeightQuery:
    """Terrain heights under a fixed number of points; the output is allocated once.

    Attributes:
        heights: (point_count,) float32 wp.array [m], filled by :meth:`update`.
    """

    def __init__(self, grid: HeightGrid, point_count: int):
        self.grid = grid
        self.point_count = int(point_count)
        self.heights = wp.zeros(self.point_count, dtype=wp.float32, device=grid.device)

    def update(self, points: wp.array) -> wp.array:
        """Heights [m] under ``points`` ((point_count,) wp.vec3, world frame [m]; z unused)."""
        if points.shape[0] != self.point_count:
            raise ValueError(f"expected {self.point_count} points, got {points.shape[0]}")
        wp.launch(terrain_heights_kernel, dim=self.point_count, inputs=[*self.grid.kernel_args(), points],
                  outputs=[self.heights], device=self.grid.device)
        return self.heights


class HeightScan:
    """Privileged height scan: a yaw-aligned grid of points around each robot base.

    Point k = ix * len(y_offsets) + iy sits at (x_offsets[ix], y_offsets[iy]) [m] in the base's
    heading frame (legged_gym order and defaults: 17 x 11 points, 0.1 m apart).

    Attributes:
        heights: (env_count, point_count) float32 wp.array2d: terrain height minus base height [m]
            (negative when the ground is below the base), filled by :meth:`update`.
    """

    def __init__(self, grid: HeightGrid, env_count: int, *, x_offsets=SCAN_X, y_offsets=SCAN_Y,
                 body_offset: int = 0, body_stride: int = 1):
        xs = np.asarray(x_offsets, dtype=np.float32)
        ys = np.asarray(y_offsets, dtype=np.float32)
        offsets = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
        self.grid = grid
        self.env_count = int(env_count)
        self.point_count = int(offsets.shape[0])
        self.body_offset = int(body_offset)
        self.body_stride = int(body_stride)
        self.offsets = wp.array(offsets, dtype=wp.vec2, device=grid.device)
        self.heights = wp.zeros((self.env_count, self.point_count), dtype=wp.float32, device=grid.device)

    def update(self, body_q: wp.array) -> wp.array:
        """Scan around the bases in ``body_q`` (wp.transform array, e.g. ``State.body_q``)."""
        last = self.body_offset + (self.env_count - 1) * self.body_stride
        if body_q.shape[0] <= last:
            raise ValueError(f"body_q has {body_q.shape[0]} entries; env {self.env_count - 1} needs index {last}")
        wp.launch(height_scan_kernel, dim=(self.env_count, self.point_count),
                  inputs=[*self.grid.kernel_args(), body_q, self.body_offset, self.body_stride, self.offsets],
                  outputs=[self.heights], device=self.grid.device)
        return self.heights

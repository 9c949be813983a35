"""Terrain height lookup on the device: a ``@wp.func`` and the privileged height scan
(their host side: ``slr_warp/envs/terrain.py``).

The grid is ``heights[iy, ix]`` [m] at world x = origin_x + ix * scale, y = origin_y + iy * scale
(the layout of ``slr_warp.terrains.Terrain``). Lookups interpolate bilinearly within a grid
square and clamp to the edge outside the grid. (The collision surface is the triangulated grid,
so on a non-planar square the two differ by at most the square's twist; they agree on every
sample and on planar squares.)
"""

from __future__ import annotations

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

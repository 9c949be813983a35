"""Build the height grid and cell table of a terrain from a :class:`TerrainConfig`.

World layout: heights[iy, ix] is the height [m] at x = origin_xy[0] + ix * horizontal_scale,
y = origin_xy[1] + iy * horizontal_scale (rows along y, columns along x, as Newton and MuJoCo
store heightfields). Grid cell (level l, column c) covers [l, l + 1) * cell_size in x and
[c, c + 1) * cell_size in y; the border lies outside [0, levels * cell_size] x
[0, columns * cell_size]. Every random draw comes from ``numpy.random.default_rng`` seeded by
(seed, level, column), so a terrain is a pure function of its config.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .cells import CELL_BUILDERS, cell_frame
from .config import TERRAIN_TYPES, TerrainConfig, samples_per, validate_config


@dataclass
class Terrain:
    """A generated terrain: the height grid plus one spawn point per cell."""

    heights: np.ndarray
    """(ny, nx) float32 absolute heights [m], heights[iy, ix]."""
    horizontal_scale: float
    """Sample spacing [m]."""
    origin_xy: tuple[float, float]
    """World (x, y) of sample [0, 0] [m]."""
    cell_size: tuple[float, float]
    """Cell extent (x, y) [m]."""
    cell_origins: np.ndarray
    """(levels, columns, 3) float32 spawn points [m]: cell centre xy, highest z near the centre."""
    cell_levels: np.ndarray
    """(levels, columns) int32 curriculum level of each cell."""
    cell_types: np.ndarray
    """(levels, columns) int32 index into ``TERRAIN_TYPES``."""
    segment_labels: tuple[str, ...] = ()
    """Analysis course only: label of each piece, in walking order."""
    segment_bounds: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))
    """(segments, 2) float32 world x [m] where each course piece starts and ends."""

    @property
    def level_count(self) -> int:
        return int(self.cell_origins.shape[0])

    @property
    def column_count(self) -> int:
        return int(self.cell_origins.shape[1])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """World (x_min, y_min, x_max, y_max) covered by the samples [m]."""
        ny, nx = self.heights.shape
        x0, y0 = self.origin_xy
        return (x0, y0, x0 + (nx - 1) * self.horizontal_scale, y0 + (ny - 1) * self.horizontal_scale)

    @property
    def cell_difficulties(self) -> np.ndarray:
        """(levels, columns) float32 difficulty d = level / level_count."""
        return (self.cell_levels / float(self.level_count)).astype(np.float32)

    def cell_type_names(self) -> np.ndarray:
        """(levels, columns) array of type names."""
        return np.asarray(TERRAIN_TYPES, dtype=object)[self.cell_types]


def column_types(cfg: TerrainConfig) -> list[tuple[str, float]]:
    """Type and slope sign of each grid column, chosen by column fraction (legged_gym curriculum).

    Column c uses the first type whose cumulative share exceeds c / column_count + 0.001; a smooth
    slope column in the first half of its type's share is centre-low (sign -1), else +1.
    """
    names = [name for name in cfg.type_shares]
    shares = np.array([cfg.type_shares[name] for name in names], dtype=np.float64)
    upper = np.cumsum(shares)
    last = max(k for k, share in enumerate(shares) if share > 0.0)
    out = []
    for column in range(cfg.column_count):
        choice = column / cfg.column_count + 0.001
        hits = np.nonzero(choice < upper)[0]
        k = int(hits[0]) if hits.size else last
        sign = 1.0
        if names[k] == "smooth_slope" and choice < upper[k] - 0.5 * shares[k]:
            sign = -1.0
        out.append((names[k], sign))
    return out


def generate_terrain(cfg: TerrainConfig) -> Terrain:
    """Generate the terrain described by ``cfg`` (grid or analysis course); raises ValueError on
    an invalid config."""
    validate_config(cfg)
    if cfg.layout == "course":
        return _generate_course(cfg)
    return _generate_grid(cfg)


def _round_heights(heights: np.ndarray, cfg: TerrainConfig) -> np.ndarray:
    if cfg.vertical_scale > 0.0:
        heights = np.round(heights / cfg.vertical_scale) * cfg.vertical_scale
    return (heights + 0.0).astype(np.float32)  # + 0.0 turns -0.0 into 0.0


def _spawn_z(heights: np.ndarray, ix: int, iy: int, window_half: int) -> float:
    return float(heights[iy - window_half: iy + window_half + 1, ix - window_half: ix + window_half + 1].max())


def _generate_grid(cfg: TerrainConfig) -> Terrain:
    h = cfg.horizontal_scale
    frame = cell_frame(cfg)
    n = frame.size
    border = samples_per(cfg.border_size, h)
    levels, columns = cfg.level_count, cfg.column_count
    heights = np.zeros((2 * border + columns * n + 1, 2 * border + levels * n + 1))
    types = column_types(cfg)
    cell_types = np.zeros((levels, columns), np.int32)
    for level in range(levels):
        difficulty = level / levels
        for column, (name, sign) in enumerate(types):
            rng = np.random.default_rng([cfg.seed, level, column])
            cell = CELL_BUILDERS[name](frame, cfg, difficulty, rng, sign)
            x0, y0 = border + level * n, border + column * n
            heights[y0:y0 + n, x0:x0 + n] = cell
            cell_types[level, column] = TERRAIN_TYPES.index(name)
    heights = _round_heights(heights, cfg)

    window_half = min(int(round(0.5 * cfg.spawn_window / h)), frame.half)
    origins = np.zeros((levels, columns, 3), np.float32)
    for level in range(levels):
        for column in range(columns):
            ix, iy = border + level * n + frame.half, border + column * n + frame.half
            origins[level, column] = ((level + 0.5) * cfg.cell_size, (column + 0.5) * cfg.cell_size,
                                      _spawn_z(heights, ix, iy, window_half))
    cell_levels = np.repeat(np.arange(levels, dtype=np.int32)[:, None], columns, axis=1)
    return Terrain(heights=heights, horizontal_scale=h, origin_xy=(-border * h, -border * h),
                   cell_size=(cfg.cell_size, cfg.cell_size), cell_origins=origins,
                   cell_levels=cell_levels, cell_types=cell_types)


def course_profile(cfg: TerrainConfig) -> tuple[np.ndarray, list[tuple[str, int, int]]]:
    """Height [m] of the course at each sample along x (border excluded, one extra end sample)
    and (label, first sample, end sample) of each piece."""
    h = cfg.horizontal_scale
    total = sum(samples_per(seg.length, h) for seg in cfg.course_segments)
    profile = np.zeros(total + 1)
    bounds = []
    start, z = 0, 0.0
    for seg in cfg.course_segments:
        count = samples_per(seg.length, h)
        local = np.arange(count + 1)
        if seg.kind == "slope":
            profile[start:start + count + 1] = z + seg.rise * local / count
        elif seg.kind == "stairs":
            width = samples_per(seg.step_width, h)
            steps = max(1, int(round(count / width)))
            riser = seg.rise / steps
            profile[start:start + count + 1] = z + riser * np.minimum(local // width, steps)
        else:
            profile[start:start + count + 1] = z
        z = z + seg.rise
        bounds.append((seg.label, start, start + count))
        start += count
    return profile, bounds


def _generate_course(cfg: TerrainConfig) -> Terrain:
    h = cfg.horizontal_scale
    border = samples_per(cfg.border_size, h)
    profile, bounds = course_profile(cfg)
    width = samples_per(cfg.course_width, h)
    row = np.concatenate([np.full(border, profile[0]), profile, np.full(border, profile[-1])])
    heights = _round_heights(np.repeat(row[None, :], 2 * border + width + 1, axis=0), cfg)

    length = (profile.size - 1) * h
    first_label, first_start, first_end = bounds[0]
    spawn_ix = border + (first_start + first_end) // 2
    spawn = np.array([[[spawn_ix * h - border * h, 0.0, heights[border + width // 2, spawn_ix]]]], np.float32)
    origin_xy = (-border * h, -0.5 * width * h - border * h)
    segment_bounds = np.array([[a * h, b * h] for _, a, b in bounds], np.float32).reshape(-1, 2)
    return Terrain(heights=heights, horizontal_scale=h, origin_xy=origin_xy,
                   cell_size=(length, width * h), cell_origins=spawn,
                   cell_levels=np.zeros((1, 1), np.int32),
                   cell_types=np.full((1, 1), TERRAIN_TYPES.index("course"), np.int32),
                   segment_labels=tuple(label for label, _, _ in bounds), segment_bounds=segment_bounds)

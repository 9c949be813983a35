"""Height profiles of one curriculum cell per terrain type.

Each ``cell_<type>`` function returns a (n, n) float64 array of heights [m] for a square cell of
n = cell_size / horizontal_scale samples (n even), indexed [j, i] with j along y and i along x;
sample (j, i) sits at (i, j) * horizontal_scale from the cell's lower corner, so the cell centre
is sample (n / 2, n / 2). Shapes are pyramids around the centre measured in the Chebyshev
distance r = max(|i - n/2|, |j - n/2|) (in samples); e = n/2 - r is the distance from the cell
edge. Cells that are zero on their edge join their neighbours without a seam.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import TerrainConfig, samples_per


@dataclass(frozen=True)
class CellFrame:
    """Index geometry shared by all cells of one grid."""

    size: int
    """Samples per cell side (even)."""
    half: int
    """size // 2: index of the centre sample."""
    platform_half: int
    """Platform half-side in samples: the platform is r <= platform_half."""
    scale: float
    """Horizontal scale [m]."""
    r: np.ndarray
    """(size, size) int Chebyshev distance from the centre, in samples."""
    e: np.ndarray
    """(size, size) int distance from the cell edge, half - r, in samples."""


def cell_frame(cfg: TerrainConfig) -> CellFrame:
    size = samples_per(cfg.cell_size, cfg.horizontal_scale)
    half = size // 2
    idx = np.abs(np.arange(size) - half)
    r = np.maximum(idx[:, None], idx[None, :])
    platform_half = min(int(round(0.5 * cfg.platform_size / cfg.horizontal_scale)), half - 1)
    return CellFrame(size, half, platform_half, cfg.horizontal_scale, r, half - r)


def quantize(value: float, unit: float) -> float:
    """``value`` rounded to a multiple of ``unit`` (unchanged when unit is 0)."""
    return value if unit <= 0.0 else round(value / unit) * unit


def step_height(cfg: TerrainConfig, difficulty: float) -> float:
    """Stair riser height [m] at difficulty d: 0.05 + 0.18 d, rounded to the vertical scale."""
    return quantize(cfg.step_height_base + cfg.step_height_gain * difficulty, cfg.vertical_scale)


def step_width_samples(cfg: TerrainConfig) -> int:
    """Stair tread width in samples (0.31 m -> 3 at 0.1 m)."""
    return max(1, int(round(cfg.step_width / cfg.horizontal_scale)))


def obstacle_height(cfg: TerrainConfig, difficulty: float) -> float:
    """Discrete obstacle height [m] at difficulty d: 0.05 + 0.2 d, rounded to the vertical scale."""
    return quantize(cfg.obstacle_height_base + cfg.obstacle_height_gain * difficulty, cfg.vertical_scale)


def cell_flat(frame: CellFrame, cfg: TerrainConfig, difficulty: float, rng: np.random.Generator, sign: float):
    return np.zeros((frame.size, frame.size))


def cell_smooth_slope(frame, cfg, difficulty, rng, sign):
    """Pyramid of grade ``sign * 0.4 d``: zero on the edge, flat on the platform."""
    grade = sign * cfg.slope_gain * difficulty
    return grade * frame.scale * np.minimum(frame.e, frame.half - frame.platform_half)


def cell_rough_slope(frame, cfg, difficulty, rng, sign):
    """Centre-high pyramid of grade 0.4 d plus uniform noise on a coarse lattice, interpolated."""
    base = cell_smooth_slope(frame, cfg, difficulty, rng, 1.0)
    if cfg.rough_noise <= 0.0:
        return base
    spacing = cfg.rough_noise_spacing
    node_count = int(np.ceil(frame.size * frame.scale / spacing)) + 1
    step = cfg.rough_noise_step if cfg.rough_noise_step > 0.0 else cfg.rough_noise
    level_count = int(round(2.0 * cfg.rough_noise / step))
    nodes = -cfg.rough_noise + step * rng.integers(0, level_count + 1, size=(node_count, node_count))
    coords = np.arange(frame.size) * frame.scale / spacing
    k = np.minimum(np.floor(coords).astype(int), node_count - 2)
    t = coords - k
    along_x = nodes[:, k] * (1.0 - t) + nodes[:, k + 1] * t  # (node_count, size): rows are y nodes
    noise = along_x[k, :] * (1.0 - t)[:, None] + along_x[k + 1, :] * t[:, None]
    return base + noise


def cell_stairs(frame, cfg, difficulty, rng, sign):
    """Square pyramid of steps: tread width w, riser step_height(d), as many steps as fit outside
    the platform. ``sign`` +1 puts the top at the centre (stairs down from the spawn), -1 the
    bottom (stairs up)."""
    width = step_width_samples(cfg)
    count = (frame.half - frame.platform_half) // width
    return sign * step_height(cfg, difficulty) * np.minimum(frame.e // width, count)


def cell_stairs_up(frame, cfg, difficulty, rng, sign):
    return cell_stairs(frame, cfg, difficulty, rng, -1.0)


def cell_stairs_down(frame, cfg, difficulty, rng, sign):
    return cell_stairs(frame, cfg, difficulty, rng, 1.0)


def cell_discrete(frame, cfg, difficulty, rng, sign):
    """Random rectangles of height in {-h, -h/2, h/2, h}, h = obstacle_height(d), platform clear.

    Sizes and corners are drawn on a 4-sample lattice, as legged_gym does."""
    height = obstacle_height(cfg, difficulty)
    half_height = quantize(0.5 * height, cfg.vertical_scale)
    levels = np.array([-height, -half_height, half_height, height])
    size_min = max(1, int(cfg.obstacle_size_min / frame.scale))
    size_max = max(size_min + 1, int(cfg.obstacle_size_max / frame.scale))
    sizes = np.arange(size_min, size_max, 4)
    out = np.zeros((frame.size, frame.size))
    for _ in range(cfg.obstacle_count):
        sx, sy = rng.choice(sizes), rng.choice(sizes)
        x0 = rng.choice(np.arange(0, max(1, frame.size - sx), 4))
        y0 = rng.choice(np.arange(0, max(1, frame.size - sy), 4))
        out[y0:y0 + sy, x0:x0 + sx] = rng.choice(levels)
    out[frame.r <= frame.platform_half] = 0.0
    return out


def cell_stepping_stones(frame, cfg, difficulty, rng, sign):
    """Rows of square stones (top at 0) over a pit; each row along x starts at a random offset."""
    stone = max(1, int(round(cfg.stone_size_base * (1.05 - difficulty) / frame.scale)))
    gap_m = cfg.stone_gap_easy if difficulty == 0.0 else cfg.stone_gap
    gap = int(round(gap_m / frame.scale))
    out = np.full((frame.size, frame.size), -cfg.pit_depth)
    for y0 in range(0, frame.size, stone + gap):
        x0 = int(rng.integers(0, stone))
        out[y0:y0 + stone, 0:max(0, x0 - gap)] = 0.0
        for xs in range(x0, frame.size, stone + gap):
            out[y0:y0 + stone, xs:xs + stone] = 0.0
    out[frame.r <= frame.platform_half] = 0.0
    return out


def cell_gaps(frame, cfg, difficulty, rng, sign):
    """A square trench of width gap_gain * d [m] and depth pit_depth around the platform."""
    gap = int(round(cfg.gap_gain * difficulty / frame.scale))
    out = np.zeros((frame.size, frame.size))
    trench = (frame.r > frame.platform_half) & (frame.r <= frame.platform_half + gap)
    out[trench] = -cfg.pit_depth
    return out


def cell_waves(frame, cfg, difficulty, rng, sign):
    """A * sin(2 pi k u / L) * sin(2 pi k v / L) over local (u, v), A = wave_gain * d, k waves per
    cell side; zero on the edge and faded in over 1 m beyond the platform."""
    waves = max(1, int(round(frame.size * frame.scale / cfg.wave_length)))
    phase = 2.0 * np.pi * waves * np.arange(frame.size) / frame.size
    profile = np.sin(phase)
    ramp_samples = max(1, int(round(1.0 / frame.scale)))
    ramp = np.clip((frame.r - frame.platform_half) / ramp_samples, 0.0, 1.0)
    return cfg.wave_gain * difficulty * ramp * profile[:, None] * profile[None, :]


CELL_BUILDERS = {
    "flat": cell_flat,
    "smooth_slope": cell_smooth_slope,
    "rough_slope": cell_rough_slope,
    "stairs_up": cell_stairs_up,
    "stairs_down": cell_stairs_down,
    "discrete": cell_discrete,
    "stepping_stones": cell_stepping_stones,
    "gaps": cell_gaps,
    "waves": cell_waves,
}
"""Type name -> function(frame, cfg, difficulty, rng, sign) -> (n, n) heights [m]."""

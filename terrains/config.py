"""Terrain configuration: one plain dataclass and the functions that build the presets.

Defaults follow the legged_gym terrain used by the released SLR code (10 levels x 20 columns of
8 m x 8 m cells, 0.1 m horizontal and 0.005 m vertical resolution; type shares and per-type
difficulty formulas of ``legged_gym/utils/terrain.py``). All lengths are in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

# Every cell type the generator knows; a cell's type id is its index in this tuple.
TERRAIN_TYPES: tuple[str, ...] = (
    "flat",
    "smooth_slope",
    "rough_slope",
    "stairs_up",
    "stairs_down",
    "discrete",
    "stepping_stones",
    "gaps",
    "waves",
    "course",
)

# Types a grid may be built from ("course" is the single cell of the analysis course).
GRID_TYPES: tuple[str, ...] = TERRAIN_TYPES[:-1]

# legged_gym terrain_proportions of the released code, in legged_gym's order.
PAPER_TYPE_SHARES: dict[str, float] = {
    "smooth_slope": 0.1,
    "rough_slope": 0.1,
    "stairs_up": 0.35,
    "stairs_down": 0.25,
    "discrete": 0.2,
}

COURSE_SEGMENT_KINDS: tuple[str, ...] = ("flat", "slope", "stairs")


@dataclass(frozen=True)
class CourseSegment:
    """One straight piece of the analysis course, walked along +x.

    Attributes:
        label: name of the piece for analysis plots (e.g. ``"slope_up"``).
        kind: ``"flat"``, ``"slope"`` (constant grade) or ``"stairs"`` (equal steps).
        length: length along x [m]; a multiple of the horizontal scale.
        rise: height gained over the piece [m] (negative goes down); 0 for flat.
        step_width: tread width of a stairs piece [m]; the piece has round(length / step_width)
            steps: a riser every step_width, the first one tread after the start of the piece
            and the last at its end.
    """

    label: str
    kind: str
    length: float
    rise: float = 0.0
    step_width: float = 0.3


@dataclass
class TerrainConfig:
    """Everything the generator needs; ``layout`` picks a curriculum grid or the analysis course.

    Grid layout (legged_gym "curriculum"): level l runs along +x, column c along +y; cell (l, c)
    covers [l, l + 1) x [c, c + 1) times ``cell_size`` in world xy and has difficulty
    d = l / level_count. Column c takes its type from the cumulative ``type_shares`` at the column
    fraction c / column_count + 0.001. A flat border of ``border_size`` surrounds the cells.
    """

    layout: str = "grid"
    """``"grid"`` (levels x columns of cells) or ``"course"`` (the straight analysis course)."""
    level_count: int = 10
    column_count: int = 20
    cell_size: float = 8.0
    """Side of a square cell [m]; cell_size / horizontal_scale must be an even integer."""
    horizontal_scale: float = 0.1
    """Spacing of the height samples in x and y [m]."""
    vertical_scale: float = 0.005
    """Heights are rounded to multiples of this [m]; 0 keeps them unrounded."""
    border_size: float = 10.0
    """Flat margin around the cells [m] (legged_gym uses 25 m; 10 m keeps the default mesh at
    3.6 M triangles instead of 5.5 M while leaving >= 14 m of ground beyond any spawn point)."""
    type_shares: dict[str, float] = field(default_factory=lambda: dict(PAPER_TYPE_SHARES))
    """Share of the columns per type, in layout order (insertion order); sums to 1."""
    platform_size: float = 3.0
    """Side of the flat spawn platform at the centre of each cell [m] (legged_gym: 3 m)."""
    spawn_window: float = 2.0
    """Side of the square around a cell centre whose highest sample gives the spawn z [m]."""
    seed: int = 0

    # Slopes: grade = slope_gain * d; smooth slopes split their columns into a centre-low half
    # (walk up from the spawn) and a centre-high half, rough slopes are centre-high.
    slope_gain: float = 0.4
    rough_noise: float = 0.05
    """Rough slopes add uniform noise in [-rough_noise, rough_noise] [m] ..."""
    rough_noise_step: float = 0.005
    """... drawn on multiples of this [m] ..."""
    rough_noise_spacing: float = 0.2
    """... at nodes this far apart [m], linearly interpolated in between."""

    # Stairs: step height = step_height_base + step_height_gain * d, rounded to vertical_scale;
    # the tread width is rounded to whole samples (0.31 m -> 0.3 m at 0.1 m scale, as legged_gym).
    step_width: float = 0.31
    step_height_base: float = 0.05
    step_height_gain: float = 0.18

    # Discrete obstacles: rectangles of height +/-h or +/-h/2 with h = base + gain * d.
    obstacle_height_base: float = 0.05
    obstacle_height_gain: float = 0.2
    obstacle_count: int = 20
    obstacle_size_min: float = 1.0
    obstacle_size_max: float = 2.0

    # Stepping stones: square stones of side stone_size_base * (1.05 - d) [m], separated by
    # stone_gap (stone_gap_easy at d = 0), over a pit of depth pit_depth.
    stone_size_base: float = 1.5
    stone_gap: float = 0.1
    stone_gap_easy: float = 0.05
    pit_depth: float = 1.0
    """Depth of stepping-stone pits and gaps below the surface [m] (legged_gym uses deeper)."""

    # Gaps: a square trench of width gap_gain * d [m] around the platform.
    gap_gain: float = 1.0

    # Waves: amplitude wave_gain * d [m], wavelength ~ wave_length [m], ramped in over 1 m
    # outside the platform.
    wave_gain: float = 0.2
    wave_length: float = 2.0

    # Course layout only.
    course_segments: tuple[CourseSegment, ...] = ()
    course_width: float = 4.0
    """Width of the analysis course in y [m], border not included."""


def rough_terrain() -> TerrainConfig:
    """The paper's training terrain: 10 x 20 cells, legged_gym shares and formulas."""
    return TerrainConfig()


def flat_terrain() -> TerrainConfig:
    """Flat cells on the same 10 x 20 layout, for velocity-tracking evaluation."""
    return TerrainConfig(type_shares={"flat": 1.0})


def all_types_terrain() -> TerrainConfig:
    """Every grid type in equal shares (2 columns each), to look at them side by side."""
    types = GRID_TYPES
    return TerrainConfig(column_count=2 * len(types), type_shares={name: 1.0 / len(types) for name in types})


def analysis_course() -> TerrainConfig:
    """The latent-analysis course: up-slope, descending stairs, flat, ascending stairs in a row.

    Walked along +x from the spawn at the centre of the first flat piece; 0.15 grade over 8 m,
    12 steps of 0.1 m x 0.3 m down, 6 m flat, 12 steps up, then a flat landing.
    """
    segments = (
        CourseSegment("start", "flat", 2.0),
        CourseSegment("slope_up", "slope", 8.0, rise=1.2),
        CourseSegment("stairs_down", "stairs", 3.6, rise=-1.2, step_width=0.3),
        CourseSegment("flat", "flat", 6.0),
        CourseSegment("stairs_up", "stairs", 3.6, rise=1.2, step_width=0.3),
        CourseSegment("end", "flat", 3.0),
    )
    return TerrainConfig(layout="course", level_count=1, column_count=1, border_size=2.0,
                         type_shares={"course": 1.0}, course_segments=segments)


PRESETS = {
    "rough": rough_terrain,
    "flat": flat_terrain,
    "all-types": all_types_terrain,
    "analysis": analysis_course,
}
"""Named configurations for the command line."""


SCENE_SUFFIXES = (".usda", ".usdc", ".usd")
"""File endings of the terrain scenes ``slr-terrain`` writes and ``--terrain`` reads."""


def spec_problem(spec: str) -> str | None:
    """Why ``--terrain spec`` names no terrain (an unknown name, a scene file that is not there), or
    None. Cheap: nothing is generated or read."""
    if spec == "plane" or spec in PRESETS:
        return None
    if spec.endswith(SCENE_SUFFIXES):
        path = Path(spec)
        if path.is_dir():
            return f"--terrain {spec}: is a folder, not a scene file"
        if not path.is_file():
            return f"--terrain {spec}: no such scene file"
        return None
    names = ", ".join(["plane", *PRESETS])
    return f"unknown terrain '{spec}': use one of {names}, or a .usda/.usdc file from slr-terrain"


def preset(name: str) -> TerrainConfig:
    """Build the named preset (``rough``, ``flat``, ``all-types``, ``analysis``)."""
    if name not in PRESETS:
        raise ValueError(f"unknown terrain preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]()


def _is_multiple(value: float, unit: float) -> bool:
    ratio = value / unit
    return abs(ratio - round(ratio)) < 1e-6


def samples_per(length: float, unit: float) -> int:
    """Number of sample spacings in ``length`` (a checked multiple of ``unit``)."""
    return int(round(length / unit))


MAX_SAMPLES = 50_000_000
"""Most height samples a terrain may have (400 MB as float64; the rough preset has ~1.8 million)."""


def _check_sample_count(cfg: TerrainConfig, length_x: float, length_y: float) -> None:
    """Refuse a grid that would not fit in memory: ``length_x`` x ``length_y`` metres inside the border."""
    h, border = cfg.horizontal_scale, 2.0 * cfg.border_size
    count = (length_x + border) / h * ((length_y + border) / h)
    if count > MAX_SAMPLES:
        raise ValueError(f"horizontal_scale {h} m gives {count:.3g} height samples over "
                         f"{length_x + border:g} m x {length_y + border:g} m, more than {MAX_SAMPLES:,}: "
                         "use a larger horizontal_scale or fewer, smaller cells")


def validate_config(cfg: TerrainConfig) -> None:
    """Raise ValueError naming the first setting that cannot produce a terrain."""
    if cfg.layout not in ("grid", "course"):
        raise ValueError(f"layout must be 'grid' or 'course', got {cfg.layout!r}")
    for name in ("horizontal_scale", "cell_size", "platform_size", "step_width", "spawn_window"):
        value = getattr(cfg, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be positive, got {value}")
    if not (math.isfinite(cfg.vertical_scale) and cfg.vertical_scale >= 0.0):
        raise ValueError(f"vertical_scale must be >= 0, got {cfg.vertical_scale}")
    if not (math.isfinite(cfg.border_size) and cfg.border_size >= 0.0):
        raise ValueError(f"border_size must be >= 0, got {cfg.border_size}")
    h = cfg.horizontal_scale
    if not _is_multiple(cfg.border_size, h):
        raise ValueError(f"border_size {cfg.border_size} m is not a multiple of horizontal_scale {h} m")
    if cfg.layout == "course":
        _validate_course(cfg)
        length = sum(seg.length for seg in cfg.course_segments)
        _check_sample_count(cfg, length, cfg.course_width)
        return
    if cfg.level_count < 1 or cfg.column_count < 1:
        raise ValueError(f"level_count and column_count must be >= 1, got {cfg.level_count}, {cfg.column_count}")
    _check_sample_count(cfg, cfg.level_count * cfg.cell_size, cfg.column_count * cfg.cell_size)
    if not _is_multiple(cfg.cell_size, h) or samples_per(cfg.cell_size, h) % 2 != 0:
        raise ValueError(f"cell_size / horizontal_scale must be an even integer, got {cfg.cell_size} / {h}")
    if cfg.platform_size >= cfg.cell_size:
        raise ValueError(f"platform_size {cfg.platform_size} m must be smaller than cell_size {cfg.cell_size} m")
    validate_shares(cfg.type_shares)


def validate_shares(shares: dict[str, float]) -> None:
    """Raise ValueError unless ``shares`` names grid types with non-negative shares summing to 1."""
    if not shares:
        raise ValueError("type_shares is empty; give at least one terrain type")
    for name, share in shares.items():
        if name not in GRID_TYPES:
            raise ValueError(f"unknown terrain type {name!r}; known types: {', '.join(GRID_TYPES)}")
        if not (math.isfinite(share) and share >= 0.0):
            raise ValueError(f"share of {name!r} must be >= 0, got {share}")
    total = sum(shares.values())
    if abs(total - 1.0) > 1e-6:
        raise ValueError(f"type shares must sum to 1, got {total:.6g}")


def _validate_course(cfg: TerrainConfig) -> None:
    h = cfg.horizontal_scale
    if not cfg.course_segments:
        raise ValueError("a course layout needs at least one course segment")
    if not (cfg.course_width > 0.0 and _is_multiple(cfg.course_width, h)):
        raise ValueError(f"course_width must be a positive multiple of horizontal_scale, got {cfg.course_width}")
    for seg in cfg.course_segments:
        if seg.kind not in COURSE_SEGMENT_KINDS:
            raise ValueError(f"course segment {seg.label!r}: kind must be one of {COURSE_SEGMENT_KINDS}")
        if not (seg.length > 0.0 and _is_multiple(seg.length, h)):
            raise ValueError(f"course segment {seg.label!r}: length must be a positive multiple of {h} m")
        if seg.kind == "stairs" and not (seg.step_width > 0.0 and _is_multiple(seg.step_width, h)):
            raise ValueError(f"course segment {seg.label!r}: step_width must be a positive multiple of {h} m")

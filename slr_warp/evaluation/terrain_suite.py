"""Test terrains for the terrain evaluation: straight tracks side by side on one height grid.

Each track is a strip ``track_width`` wide along world +y, walked along +x: a flat run-up from
the spawn point, the feature (stairs, a single step, a slope, a curb, rough ground, or nothing),
then flat ground at the feature's end height. Track k covers y in [k w, (k + 1) w); its spawn
point is (``spawn_x``, (k + 1/2) w) and its goal line ``x_target`` lies ``landing`` metres past
the feature. Heights are sampled every ``horizontal_scale`` metres (default 0.058 m = 29 cm / 5,
so a 29 cm tread is exactly five samples); every feature position is snapped to the samples.
On the heightfield a riser rises between two neighbouring samples, so its "edge" is reported at
the midpoint between them.

The ``box_*`` kinds (``box_stairs_up``, ``box_stairs_down``, ``box_step``) build the same profile
as their heightfield kind from static boxes with vertical faces at those midpoints, standing on a
flat heightfield section: the risers of legged_gym's triangle-mesh stairs, which a heightfield
(piecewise linear between samples) cannot have. ``TestTerrain.terrain`` holds the surface as
sampled heights for the env's height lookups; the solid ground is ``collision_heights`` plus
``boxes`` (see :class:`slr_warp.evaluation.track_ground.TrackGround`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from slr_warp.terrains.config import TERRAIN_TYPES
from slr_warp.terrains.generator import Terrain

BOX_KINDS = {"box_stairs_up": "stairs_up", "box_stairs_down": "stairs_down", "box_step": "step"}
"""Box track kind -> the heightfield kind whose profile it builds from boxes."""
TRACK_KINDS = ("flat", "stairs_up", "stairs_down", "step", "slope_up", "slope_down", "curb", "rough", *BOX_KINDS)

__all__ = [
    "BOX_KINDS", "KIND_DEFAULTS", "TRACK_KINDS", "Track", "TrackSpec", "TestTerrain", "build_test_terrain", "default_suite",
    "parse_track", "track_problems",
]


@dataclass(frozen=True)
class TrackSpec:
    """One test track.

    Attributes:
        kind: one of ``TRACK_KINDS``.
        height: riser height of stairs, height of a step or curb, amplitude of rough ground [m].
        tread: stairs tread width [m].
        step_count: number of stairs.
        slope_deg: slope angle [deg].
        length: length along x of a slope, a curb's top or the rough patch [m].
        name: label in reports (built from the other fields when empty).
    """

    kind: str
    height: float = 0.0
    tread: float = 0.29
    step_count: int = 10
    slope_deg: float = 0.0
    length: float = 3.0
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in TRACK_KINDS:
            raise ValueError(f"unknown track kind {self.kind!r}; choose one of {', '.join(TRACK_KINDS)}")
        if self.height < 0.0 or self.tread <= 0.0 or self.step_count < 1 or self.length <= 0.0:
            raise ValueError(f"track {self.kind}: need height >= 0, tread > 0, step_count >= 1, length > 0")
        if self.kind in ("slope_up", "slope_down") and not 0.0 < self.slope_deg < 60.0:
            raise ValueError(f"track {self.kind}: slope_deg must lie in (0, 60), got {self.slope_deg}")

    @property
    def shape(self) -> str:
        """The heightfield kind whose profile the track has (``kind`` itself unless a box kind)."""
        return BOX_KINDS.get(self.kind, self.kind)

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        cm = round(self.height * 100)
        if self.shape in ("stairs_up", "stairs_down"):
            return f"{self.kind}_{cm}x{round(self.tread * 100)}cm"
        if self.shape in ("step", "curb"):
            return f"{self.kind}_{cm}cm"
        if self.kind in ("slope_up", "slope_down"):
            return f"{self.kind}_{self.slope_deg:g}deg"
        if self.kind == "rough":
            return f"rough_{cm}cm"
        return self.kind


@dataclass
class Track:
    """A built track in world coordinates [m]."""

    spec: TrackSpec
    y_center: float
    spawn_x: float
    x_target: float
    edges: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(E,) world x of the risers / edges to get over, in walking order (stairs, step, curb)."""

    @property
    def label(self) -> str:
        return self.spec.label


@dataclass
class TestTerrain:
    """The grid of all tracks (a ``Terrain`` with 1 level x K columns) and the tracks.

    ``terrain.heights`` is the walking surface, box tops included (for height lookups);
    the solid ground is the heightfield ``collision_heights`` (flat under box tracks) plus
    ``boxes``."""

    terrain: Terrain
    tracks: list[Track]
    track_width: float
    collision_heights: np.ndarray
    """(ny, nx) float32 heights [m] of the colliding heightfield, laid out as ``terrain.heights``."""
    boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 6), np.float32))
    """(B, 6) float32 static boxes in world coordinates [m]: centre (x, y, z), half extents (x, y, z)."""


def default_suite() -> list[TrackSpec]:
    """Flat control; 16 x 29 cm stairs up and down; single steps 5-35 cm; 15 and 25 deg slopes
    up, 25 deg down; a 15 cm curb; rough ground of +/-5 cm; the 16 x 29 cm stairs and a 20 cm
    step with vertical (box) risers."""
    steps = [TrackSpec("step", height=round(0.05 * k, 2)) for k in range(1, 8)]
    return [
        TrackSpec("flat"),
        TrackSpec("stairs_up", height=0.16, tread=0.29),
        TrackSpec("stairs_down", height=0.16, tread=0.29),
        *steps,
        TrackSpec("slope_up", slope_deg=15.0),
        TrackSpec("slope_up", slope_deg=25.0),
        TrackSpec("slope_down", slope_deg=25.0),
        TrackSpec("curb", height=0.15, length=1.0),
        TrackSpec("rough", height=0.05, length=4.0),
        TrackSpec("box_stairs_up", height=0.16, tread=0.29),
        TrackSpec("box_stairs_down", height=0.16, tread=0.29),
        TrackSpec("box_step", height=0.2),
    ]


KIND_DEFAULTS: dict[str, dict[str, float]] = {
    "stairs_up": {"height": 0.16}, "stairs_down": {"height": 0.16}, "step": {"height": 0.15},
    "curb": {"height": 0.15, "length": 1.0}, "slope_up": {"slope_deg": 15.0}, "slope_down": {"slope_deg": 15.0},
    "rough": {"height": 0.05, "length": 4.0},
}
"""Options :func:`parse_track` fills in when the text leaves them out (a box kind: its heightfield
kind's)."""
KIND_DEFAULTS.update({box: KIND_DEFAULTS[shape] for box, shape in BOX_KINDS.items()})


def parse_track(text: str) -> TrackSpec:
    """``kind[:key=value,...]``, e.g. ``stairs_up:height=0.16,tread=0.29`` or ``step:height=0.2``;
    missing options take :data:`KIND_DEFAULTS` (e.g. ``curb`` is 15 cm high), then the
    :class:`TrackSpec` defaults."""
    kind, _, rest = text.partition(":")
    kind = kind.strip()
    kwargs: dict = dict(KIND_DEFAULTS.get(kind, {}))
    for item in filter(None, rest.split(",")):
        key, sep, value = item.partition("=")
        if not sep or key not in ("height", "tread", "step_count", "slope_deg", "length", "name"):
            raise ValueError(
                f"bad track option {item!r} in {text!r} (keys: height, tread, step_count, slope_deg, length, name)"
            )
        try:
            kwargs[key] = value if key == "name" else (int(value) if key == "step_count" else float(value))
        except ValueError:
            kind_of = "an integer" if key == "step_count" else "a number"
            raise ValueError(f"--track {text!r}: {key}={value!r} must be {kind_of}") from None
    return TrackSpec(kind, **kwargs)


def track_problems(texts: Sequence[str]) -> list[str]:
    """Why each of the track texts cannot be read by :func:`parse_track` (empty: all can)."""
    problems = []
    for text in texts:
        try:
            parse_track(text)
        except ValueError as exc:
            problems.append(str(exc))
    return problems


def build_test_terrain(specs: Sequence[TrackSpec], *, horizontal_scale: float = 0.058, track_width: float = 2.0,
                       spawn_x: float = 1.0, run_up: float = 1.5, landing: float = 1.0, border: float = 1.0,
                       seed: int = 0) -> TestTerrain:
    """Lay the tracks side by side and return the terrain and the tracks' geometry.

    Args:
        specs: the tracks, in order along +y.
        horizontal_scale: sample spacing [m].
        track_width: width of a track in y [m].
        spawn_x: spawn x of every track [m] (the grid starts at x = 0).
        run_up: flat distance from the spawn to the feature [m].
        landing: distance past the feature's end to the goal line [m].
        border: flat margin around the tracks at height 0 [m].
        seed: seed of the rough-ground noise.
    """
    if not specs:
        raise ValueError("give at least one track")
    h = float(horizontal_scale)
    start = int(round((spawn_x + run_up) / h))
    profiles, built = [], []
    for spec in specs:
        profile, edges, end = _profile(spec, h, start)
        profiles.append((profile, edges, end))
    length_samples = max(p.size for p, _, _ in profiles) + int(round(2.0 / h))
    width_samples = max(2, int(round(track_width / h)))
    border_samples = int(round(border / h))
    ny = 2 * border_samples + width_samples * len(specs) + 1
    nx = 2 * border_samples + length_samples + 1
    heights = np.zeros((ny, nx), np.float64)
    solid = np.zeros((ny, nx), np.float64)
    boxes = []
    rng = np.random.default_rng(seed)
    width = width_samples * h
    origins = np.zeros((1, len(specs), 3), np.float32)
    for k, (spec, (profile, edges, end)) in enumerate(zip(specs, profiles)):
        row = np.full(length_samples + 1, profile[-1])
        row[: profile.size] = profile
        y0 = border_samples + k * width_samples
        block = np.repeat(row[None, :], width_samples + 1, axis=0)
        if spec.kind == "rough":
            block += _rough_patch(block.shape, h, start, int(round(spec.length / h)), spec.height, rng)
        columns = slice(border_samples, border_samples + length_samples + 1)
        heights[y0: y0 + width_samples + 1, columns] = block
        y_center = (k + 0.5) * width
        if spec.kind in BOX_KINDS:
            boxes += _boxes(row, h, y_center, width)  # standing on the flat (zero) heightfield
        else:
            solid[y0: y0 + width_samples + 1, columns] = block
        spawn_ix = int(round(spawn_x / h))
        origins[0, k] = (spawn_ix * h, y_center, float(row[spawn_ix]))
        built.append(Track(spec, y_center, spawn_ix * h, end * h + landing, edges * h))
    terrain = Terrain(
        heights=heights.astype(np.float32), horizontal_scale=h,
        origin_xy=(-border_samples * h, -border_samples * h), cell_size=(length_samples * h, width),
        cell_origins=origins, cell_levels=np.zeros((1, len(specs)), np.int32),
        cell_types=np.full((1, len(specs)), TERRAIN_TYPES.index("course"), np.int32),
    )
    return TestTerrain(terrain, built, width, solid.astype(np.float32), np.array(boxes, np.float32).reshape(-1, 6))


def _boxes(row: np.ndarray, h: float, y_center: float, width: float) -> list[tuple[float, ...]]:
    """One box per run of equal heights > 0 in the piecewise-constant ``row`` (sample i at x = i h):
    from the midpoint before the run's first sample to the one after its last (clipped to the
    row), from z = 0 to the run's height, ``width`` wide around ``y_center``."""
    out = []
    starts = np.flatnonzero(np.diff(row, prepend=np.nan) != 0.0)
    for a, b in zip(starts, [*starts[1:], row.size]):
        top = float(row[a])
        if top > 0.0:
            x0, x1 = max(0.0, (a - 0.5) * h), min((row.size - 1) * h, (b - 0.5) * h)
            out.append((0.5 * (x0 + x1), y_center, 0.5 * top, 0.5 * (x1 - x0), 0.5 * width, 0.5 * top))
    return out


def _profile(spec: TrackSpec, h: float, start: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Heights [m] at samples 0..end of the track, riser midpoints (in samples) and the sample
    index where the feature ends."""
    kind = spec.shape
    if kind in ("stairs_up", "stairs_down"):
        tread = max(1, int(round(spec.tread / h)))
        end = start + spec.step_count * tread
        index = np.arange(end + 1)
        climbed = np.clip((index - start) // tread + 1, 0, spec.step_count)
        climbed[index < start] = 0
        edges = start + tread * np.arange(spec.step_count) - 0.5
        if kind == "stairs_up":
            return spec.height * climbed, edges, end
        return spec.height * (spec.step_count - climbed), edges, end
    if kind == "step":
        profile = np.zeros(start + 1)
        profile[start:] = spec.height
        return profile, np.array([start - 0.5]), start
    if kind == "curb":
        top = max(1, int(round(spec.length / h)))
        profile = np.zeros(start + top + 1)
        profile[start: start + top] = spec.height
        return profile, np.array([start - 0.5, start + top - 0.5]), start + top
    if kind in ("slope_up", "slope_down"):
        count = max(1, int(round(spec.length / h)))
        rise = math.tan(math.radians(spec.slope_deg)) * count * h
        ramp = np.concatenate([np.zeros(start), rise * np.arange(count + 1) / count])
        return (ramp if kind == "slope_up" else rise - ramp), np.zeros(0), start + count
    if kind == "rough":
        count = max(1, int(round(spec.length / h)))
        return np.zeros(start + count + 1), np.zeros(0), start + count
    return np.zeros(start + int(round(3.0 / h)) + 1), np.zeros(0), start + int(round(3.0 / h))


def _rough_patch(shape: tuple[int, int], h: float, start: int, count: int, amplitude: float,
                 rng: np.random.Generator, spacing: float = 0.2) -> np.ndarray:
    """Uniform noise in [-amplitude, amplitude] on nodes ``spacing`` apart, bilinearly
    interpolated, over samples start..start + count along x; zero elsewhere."""
    ny, nx = shape
    out = np.zeros(shape)
    if amplitude <= 0.0:
        return out
    xs = np.arange(count + 1) * h / spacing
    ys = np.arange(ny) * h / spacing
    nodes = rng.uniform(-amplitude, amplitude, size=(int(ys[-1]) + 2, int(xs[-1]) + 2))
    ix, iy = np.floor(xs).astype(int), np.floor(ys).astype(int)
    tx, ty = xs - ix, ys - iy
    along_x = nodes[:, ix] * (1.0 - tx) + nodes[:, ix + 1] * tx
    patch = along_x[iy, :] * (1.0 - ty)[:, None] + along_x[iy + 1, :] * ty[:, None]
    out[:, start: start + count + 1] = patch
    return out

"""The terrain feature of the env: the global Newton heightfield, the device height grid and its
lookups (height scan), and the terrain curriculum; their kernels are in ``kernels/terrain_height.py``
and ``kernels/curriculum.py``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import warp as wp

from slr_warp.envs.feature import Feature
from slr_warp.kernels.curriculum import curriculum_init_kernel, curriculum_update_kernel, mean_level_kernel
from slr_warp.kernels.terrain_height import SCAN_X, SCAN_Y, height_scan_kernel
from slr_warp.terrains.generator import Terrain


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
    def flat(cls, device=None) -> "HeightGrid":
        """Flat ground at z = 0: a 2 x 2 grid of zeros (lookups clamp to it)."""
        return cls(np.zeros((2, 2), np.float32), (-1.0, -1.0), 2.0, device=device)

    @classmethod
    def from_terrain(cls, terrain, device=None) -> "HeightGrid":
        """From a ``slr_warp.terrains.Terrain`` (or anything with heights, origin_xy, horizontal_scale)."""
        return cls(terrain.heights, terrain.origin_xy, terrain.horizontal_scale, device=device)

    def kernel_args(self) -> list:
        """The first four arguments of ``terrain_height_at`` and the kernels here."""
        return [self.heights, self.origin_x, self.origin_y, 1.0 / self.horizontal_scale]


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


class TerrainCurriculum:
    """Per-env terrain level, column and spawn origin, updated on reset without host syncs.

    Attributes (all on ``device``, shape (env_count,) unless noted):
        levels: int32 current level.
        columns: int32 column (terrain type) of each env, fixed: envs are split into equal
            consecutive blocks per column.
        env_origins: wp.vec3 spawn origin [m] of each env's current cell.
        rng_state: uint32 per-env random state.
        mean_level: (1,) float32 mean of ``levels``, refreshed by every :meth:`update`/:meth:`reset_all`.
    """

    def __init__(self, cell_origins: np.ndarray, env_count: int, *, cell_size: float,
                 episode_length_s: float, max_init_level: int = 5, seed: int = 0,
                 body_offset: int = 0, body_stride: int = 1, device=None):
        """
        Args:
            cell_origins: (levels, columns, 3) spawn points [m] (``Terrain.cell_origins``).
            env_count: number of envs.
            cell_size: cell extent along x [m]; walking farther than half of it moves an env up.
            episode_length_s: episode length [s] for the commanded distance.
            max_init_level: start levels are drawn uniformly in [0, max_init_level].
            seed: seed of the per-env random states.
            body_offset, body_stride: env i's base is body_q[body_offset + i * body_stride].
        """
        cell_origins = np.asarray(cell_origins, dtype=np.float32)
        if cell_origins.ndim != 3 or cell_origins.shape[2] != 3:
            raise ValueError(f"cell_origins must have shape (levels, columns, 3), got {cell_origins.shape}")
        if env_count < 1 or max_init_level < 0:
            raise ValueError(f"need env_count >= 1 and max_init_level >= 0, got {env_count}, {max_init_level}")
        self.env_count = int(env_count)
        self.cell_size = float(cell_size)
        self.episode_length_s = float(episode_length_s)
        self.max_init_level = int(max_init_level)
        self.seed = int(seed)
        self.body_offset = int(body_offset)
        self.body_stride = int(body_stride)
        self.cell_origins = wp.array(cell_origins, dtype=wp.vec3, device=device)
        self.device = self.cell_origins.device
        self.levels = wp.zeros(self.env_count, dtype=wp.int32, device=self.device)
        self.columns = wp.zeros(self.env_count, dtype=wp.int32, device=self.device)
        self.env_origins = wp.zeros(self.env_count, dtype=wp.vec3, device=self.device)
        self.rng_state = wp.zeros(self.env_count, dtype=wp.uint32, device=self.device)
        self.mean_level = wp.zeros(1, dtype=wp.float32, device=self.device)
        self.reset_all()

    @classmethod
    def from_terrain(cls, terrain, env_count: int, *, episode_length_s: float, **kwargs) -> "TerrainCurriculum":
        """From a ``slr_warp.terrains.Terrain``: its cell origins and x cell size."""
        return cls(terrain.cell_origins, env_count, cell_size=terrain.cell_size[0],
                   episode_length_s=episode_length_s, **kwargs)

    @property
    def level_count(self) -> int:
        return int(self.cell_origins.shape[0])

    def reset_all(self) -> None:
        """Reseed the random states and draw fresh start levels for every env."""
        wp.launch(curriculum_init_kernel, dim=self.env_count, inputs=[self.cell_origins, self.seed, self.max_init_level],
                  outputs=[self.rng_state, self.levels, self.columns, self.env_origins], device=self.device)
        self._update_mean()

    def update(self, reset_mask: wp.array, body_q: wp.array, commands: wp.array) -> None:
        """Apply the curriculum to envs with ``reset_mask`` set, before their state is reset.

        Args:
            reset_mask: (env_count,) wp.bool.
            body_q: wp.transform array holding the bases (e.g. ``State.body_q``).
            commands: (env_count, >= 2) float32; columns 0 and 1 are the commanded v_x, v_y [m/s].
        """
        wp.launch(curriculum_update_kernel, dim=self.env_count,
                  inputs=[reset_mask, body_q, self.body_offset, self.body_stride, commands, self.cell_origins,
                          self.columns, self.cell_size, self.episode_length_s],
                  outputs=[self.rng_state, self.levels, self.env_origins], device=self.device)
        self._update_mean()

    def _update_mean(self) -> None:
        self.mean_level.zero_()
        wp.launch(mean_level_kernel, dim=self.env_count, inputs=[self.levels, 1.0 / self.env_count],
                  outputs=[self.mean_level], device=self.device)




class HeightfieldTerrain(Feature):
    """A generated (or loaded) :class:`Terrain` as the env's ground.

    The grid becomes one global ``newton.Heightfield`` shared by every world; envs spawn at the
    origins of their curriculum cells (column fixed per env, level moved by the curriculum on
    resets). ``curriculum=False`` keeps every env at its start cell (evaluation courses).
    """

    def __init__(self, terrain: Terrain, *, curriculum: bool = True, max_init_level: int = 5):
        self.terrain = terrain
        self.use_curriculum = curriculum
        self.max_init_level = max_init_level
        self.grid: HeightGrid | None = None
        self.curriculum: TerrainCurriculum | None = None

    def add_to_builder(self, builder) -> None:
        """Add the global heightfield shape to a scene builder (outside any world)."""
        from slr_warp.terrains.newton_terrain import add_terrain_heightfield

        add_terrain_heightfield(builder, self.terrain)

    def setup(self, num_envs: int, device: str, *, episode_length_s: float, seed: int, body_stride: int,
              base_body: int) -> None:
        """Allocate the device-side height grid and the curriculum (once, before stepping)."""
        self.grid = HeightGrid.from_terrain(self.terrain, device=device)
        self.curriculum = TerrainCurriculum(
            self.terrain.cell_origins, num_envs, cell_size=float(self.terrain.cell_size[0]),
            episode_length_s=episode_length_s, max_init_level=self.max_init_level, seed=seed,
            body_offset=base_body, body_stride=body_stride, device=device,
        )

    @property
    def env_origins(self) -> wp.array:
        """(num_envs,) wp.vec3 spawn origins [m] of the envs' current cells."""
        return self.curriculum.env_origins

    def update_curriculum(self, reset_mask: wp.array, body_q: wp.array, commands_2d: wp.array) -> None:
        """Move the envs in ``reset_mask`` (wp.bool) up or down a level before they are reset."""
        if self.use_curriculum:
            self.curriculum.update(reset_mask, body_q, commands_2d)

    def mean_level(self) -> float:
        """Mean terrain level over envs (host sync)."""
        return float(self.curriculum.mean_level.numpy()[0])

    def restart(self) -> None:
        """The start levels and random streams again (the warm-up step may have moved an env)."""
        self.curriculum.reset_all()

    def carried_arrays(self) -> dict[str, wp.array]:
        """The curriculum's levels, random streams and mean level (the spawn origins are the env's)."""
        c = self.curriculum
        return {"terrain_levels": c.levels, "terrain_rng": c.rng_state, "terrain_mean_level": c.mean_level}


class TerrainSpecError(ValueError):
    """A --terrain value that cannot be built."""


def terrain_from_spec(spec: str, seed: int = 1) -> HeightfieldTerrain | None:
    """``plane`` -> None (ground plane); a preset name (rough, flat, all-types, analysis) -> a
    generated grid; a path to a ``.usda``/``.usdc``/``.usd`` scene written by ``slr-terrain`` -> that
    exact terrain."""
    from slr_warp.terrains import config as tcfg
    from slr_warp.terrains.generator import generate_terrain

    problem = tcfg.spec_problem(spec)
    if problem:
        raise TerrainSpecError(problem)
    if spec == "plane":
        return None
    if spec.endswith(tcfg.SCENE_SUFFIXES):
        from slr_warp.terrains.usd_io import TerrainFileError, read_terrain_usd  # needs usd-core

        try:
            terrain = read_terrain_usd(Path(spec))
        except (TerrainFileError, OSError) as exc:
            raise TerrainSpecError(f"--terrain {spec}: {exc}") from exc
        return HeightfieldTerrain(terrain, curriculum=terrain.level_count > 1)
    cfg = tcfg.preset(spec)
    cfg.seed = seed
    terrain = generate_terrain(cfg)
    return HeightfieldTerrain(terrain, curriculum=spec in ("rough", "all-types"))


"""Heightfield terrain for the env: the global Newton shape, height lookups and the curriculum."""

from __future__ import annotations

from pathlib import Path

import warp as wp

from slr_warp.kernels.curriculum import TerrainCurriculum
from slr_warp.kernels.terrain_height import HeightGrid
from slr_warp.terrains.generator import Terrain


class HeightfieldTerrain:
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


"""Terrain curriculum (legged_gym ``update_terrain_curriculum``) as Warp kernels.

On reset, env i moves up one level when it walked farther than half a cell from its spawn origin,
down one level when it walked less than half its commanded distance
(|v_cmd_xy| * episode_length_s * 0.5), never below level 0; an env pushed past the top level is
sent to a uniformly random level. It keeps its column and takes the spawn origin of its new cell.
Random draws use one persistent PCG state per env, seeded by (seed, env), so runs reproduce.
"""

from __future__ import annotations

import numpy as np
import warp as wp


@wp.kernel
def curriculum_init_kernel(
    cell_origins: wp.array2d(dtype=wp.vec3),
    seed: int,
    max_init_level: int,
    # outputs
    rng_state: wp.array(dtype=wp.uint32),
    levels: wp.array(dtype=wp.int32),
    columns: wp.array(dtype=wp.int32),
    env_origins: wp.array(dtype=wp.vec3),
):
    """Seed env i's RNG, draw its start level in [0, max_init_level] (capped at the top level),
    give it column floor(i * columns / envs) and that cell's spawn origin [m]."""
    i = wp.tid()
    level_count = cell_origins.shape[0]
    column_count = cell_origins.shape[1]
    state = wp.rand_init(seed, i)
    level = wp.min(wp.randi(state, 0, max_init_level + 1), level_count - 1)
    column = (i * column_count) // env_origins.shape[0]
    rng_state[i] = state
    levels[i] = level
    columns[i] = column
    env_origins[i] = cell_origins[level, column]


@wp.kernel
def curriculum_update_kernel(
    reset_mask: wp.array(dtype=wp.bool),
    body_q: wp.array(dtype=wp.transform),
    body_offset: int,
    body_stride: int,
    commands: wp.array2d(dtype=wp.float32),
    cell_origins: wp.array2d(dtype=wp.vec3),
    columns: wp.array(dtype=wp.int32),
    cell_size: float,
    episode_length_s: float,
    # outputs
    rng_state: wp.array(dtype=wp.uint32),
    levels: wp.array(dtype=wp.int32),
    env_origins: wp.array(dtype=wp.vec3),
):
    """Move each env with reset_mask set one level up or down and update its spawn origin [m].

    Base position: body_q[body_offset + i * body_stride]; commands[i, 0:2]: commanded
    (v_x, v_y) [m/s]; cell_size [m]; episode_length_s [s]. levels and rng_state are read and
    written."""
    i = wp.tid()
    if not reset_mask[i]:
        return
    base = wp.transform_get_translation(body_q[body_offset + i * body_stride])
    origin = env_origins[i]
    distance = wp.length(wp.vec2(base[0] - origin[0], base[1] - origin[1]))
    command_speed = wp.length(wp.vec2(commands[i, 0], commands[i, 1]))
    level = levels[i]
    if distance > 0.5 * cell_size:
        level = level + 1
    elif distance < command_speed * episode_length_s * 0.5:
        level = level - 1
    level = wp.max(level, 0)
    level_count = cell_origins.shape[0]
    if level >= level_count:
        state = rng_state[i]
        level = wp.randi(state, 0, level_count)
        rng_state[i] = state
    levels[i] = level
    env_origins[i] = cell_origins[level, columns[i]]


@wp.kernel
def mean_level_kernel(
    levels: wp.array(dtype=wp.int32),
    inv_env_count: float,
    # outputs
    mean_level: wp.array(dtype=wp.float32),
):
    """mean_level[0] += levels[i] / env_count (zero it first)."""
    i = wp.tid()
    wp.atomic_add(mean_level, 0, float(levels[i]) * inv_env_count)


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

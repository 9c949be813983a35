"""Terrain curriculum (legged_gym ``update_terrain_curriculum``) as Warp kernels (host side:
``slr_warp/envs/terrain.py``).

On reset, env i moves up one level when it walked farther than half a cell from its spawn origin,
down one level when it walked less than half its commanded distance
(|v_cmd_xy| * episode_length_s * 0.5), never below level 0; an env pushed past the top level is
sent to a uniformly random level. It keeps its column and takes the spawn origin of its new cell.
Random draws use one persistent PCG state per env, seeded by (seed, env), so runs reproduce.
"""

from __future__ import annotations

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

"""The 45-dim proprioceptive observation and its history buffer.

Observation layout (:data:`OBS_TERMS`, ``OBS_DIM = 45``): base angular velocity in the body frame
(3, scaled), projected gravity (3), commands vx, vy, yaw rate (3, scaled), joint position minus
default (12, scaled), joint velocity (12, scaled), previous action (12). Noise is uniform in
scaled units.

The history o^H holds the ``H`` most recent observations oldest to newest at a fixed address, so
that a torch view of it never moves (CUDA graphs can capture a policy reading it). Each step shifts
it by one row and writes the newest observation last; a reset env gets the current observation in
every row.
"""

from __future__ import annotations

import warp as wp

from slr_warp.robots.go2 import JOINT_COUNT

from .kinematics import FREE_JOINT_COORDS, FREE_JOINT_DOFS
from .random_streams import SITE_OBS_NOISE, stream_seed

OBS_TERMS: tuple[tuple[str, int], ...] = (
    ("base_ang_vel", 3),
    ("projected_gravity", 3),
    ("commands", 3),
    ("joint_pos", JOINT_COUNT),
    ("joint_vel", JOINT_COUNT),
    ("last_actions", JOINT_COUNT),
)
"""o_t's terms and their sizes, in layout order (the encoder's input contract)."""
OBS_SLICES: dict[str, slice] = {}
OBS_DIM = 0
for _name, _size in OBS_TERMS:
    OBS_SLICES[_name] = slice(OBS_DIM, OBS_DIM + _size)
    OBS_DIM += _size

# first index of each term after the first, for the kernels
OBS_GRAVITY = wp.constant(OBS_SLICES["projected_gravity"].start)
OBS_COMMANDS = wp.constant(OBS_SLICES["commands"].start)
OBS_JOINT_POS = wp.constant(OBS_SLICES["joint_pos"].start)
OBS_JOINT_VEL = wp.constant(OBS_SLICES["joint_vel"].start)
OBS_ACTIONS = wp.constant(OBS_SLICES["last_actions"].start)


@wp.kernel
def observation_kernel(
    base_ang_vel_b: wp.array[wp.vec3],
    projected_gravity: wp.array[wp.vec3],
    commands: wp.array[wp.vec3],
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    default_joint_pos: wp.array[float],
    last_actions: wp.array2d[float],
    coord_stride: int,
    dof_stride: int,
    obs_scales: wp.array[float],
    obs_noise: wp.array[float],
    add_noise: int,
    obs_clip: float,
    seed: int,
    step_counter: wp.array[int],
    env_mask: wp.array[wp.int32],
    only_masked: int,
    # outputs
    obs: wp.array2d[float],
):
    """Fill ``obs`` (num_envs, 45); launch dim (num_envs, 45).

    ``obs_scales``/``obs_noise`` (45) hold the per-dimension scale and noise amplitude.
    ``step_counter[0]`` decorrelates the noise from step to step without host involvement.
    With ``only_masked`` set, envs with ``env_mask[env] == 0`` are left untouched.
    """
    env, k = wp.tid()
    if only_masked != 0 and env_mask[env] == 0:
        return
    value = float(0.0)
    if k < OBS_GRAVITY:
        value = base_ang_vel_b[env][k]
    elif k < OBS_COMMANDS:
        value = projected_gravity[env][k - OBS_GRAVITY]
    elif k < OBS_JOINT_POS:
        value = commands[env][k - OBS_COMMANDS]
    elif k < OBS_JOINT_VEL:
        j = k - OBS_JOINT_POS
        value = joint_q[env * coord_stride + FREE_JOINT_COORDS + j] - default_joint_pos[j]
    elif k < OBS_ACTIONS:
        j = k - OBS_JOINT_VEL
        value = joint_qd[env * dof_stride + FREE_JOINT_DOFS + j]
    else:
        value = last_actions[env, k - OBS_ACTIONS]
    out = value * obs_scales[k]
    if add_noise != 0:
        rng = wp.rand_init(stream_seed(seed, step_counter[0], SITE_OBS_NOISE), env * OBS_DIM + k)
        out = out + wp.randf(rng, -obs_noise[k], obs_noise[k])
    obs[env, k] = wp.clamp(out, -obs_clip, obs_clip)


@wp.kernel
def history_push_kernel(
    obs: wp.array2d[float],
    fill: wp.array[wp.int32],
    only_fill: int,
    # outputs
    history: wp.array3d[float],
):
    """Push ``obs`` (N, D) into ``history`` (N, H, D), oldest first; launch dim (N, D).

    Envs with ``fill[env] != 0`` (just reset) get ``obs`` in all H rows; with ``only_fill`` set the
    other envs are left untouched instead of shifted.
    """
    env, k = wp.tid()
    if only_fill != 0 and fill[env] == 0:
        return
    h = history.shape[1]
    o = obs[env, k]
    if fill[env] != 0:
        for t in range(h):
            history[env, t, k] = o
    else:
        for t in range(h - 1):
            history[env, t, k] = history[env, t + 1, k]
        history[env, h - 1, k] = o


@wp.kernel
def command_block_kernel(
    commands: wp.array[wp.vec3],
    mask: wp.array[wp.int32],
    episode_step: wp.array[wp.int32],
    lin_scale: float,
    yaw_scale: float,
    # outputs
    obs: wp.array2d[float],
    history: wp.array3d[float],
):
    """Write the commands (vx, vy [m/s], yaw rate [rad/s]) of masked envs, scaled by (lin_scale,
    lin_scale, yaw_scale), into o_t's command block and the newest history row; launch dim N.

    An env at episode step 0 (just reset: every history row is its first observation) gets them in
    every row, as if it had been reset with them.
    """
    env = wp.tid()
    if mask[env] == 0:
        return
    c = commands[env]
    rows = history.shape[1]
    first = rows - 1
    if episode_step[env] == 0:
        first = 0
    for k in range(3):
        scale = lin_scale
        if k == 2:
            scale = yaw_scale
        obs[env, OBS_COMMANDS + k] = c[k] * scale
        for t in range(first, rows):
            history[env, t, OBS_COMMANDS + k] = c[k] * scale

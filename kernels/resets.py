"""Episode bookkeeping: terminations, time-outs, diverged worlds and masked resets.

A world ends its episode when the trunk touches the terrain (flagged by ``contacts.py``), when the base tilts past a limit, or when its time runs out. A world
whose state is not finite, or moves implausibly fast, is *diverged*: it is reset like any other
and counted in ``diverged_count``, so a long run survives a numerical blow-up.
"""

from __future__ import annotations

import warp as wp

from .kinematics import FREE_JOINT_COORDS, FREE_JOINT_DOFS
from .random_streams import SITE_EPISODE_START, SITE_RESET, stream_seed


END_REASONS: tuple[str, ...] = ("time_out", "trunk_contact", "tilt", "diverged")
"""Why an episode ends; ``termination_kernel`` writes 1 + the index here into ``end_reason``."""
END_TIME_OUT = wp.constant(END_REASONS.index("time_out") + 1)
END_TRUNK_CONTACT = wp.constant(END_REASONS.index("trunk_contact") + 1)
END_TILT = wp.constant(END_REASONS.index("tilt") + 1)
END_DIVERGED = wp.constant(END_REASONS.index("diverged") + 1)


@wp.kernel
def termination_kernel(
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    coord_stride: int,
    dof_stride: int,
    projected_gravity: wp.array[wp.vec3],
    trunk_contact: wp.array[wp.int32],
    use_trunk_contact: int,
    min_up_cos: float,
    max_joint_speed: float,
    max_base_speed: float,
    max_episode_steps: int,
    # outputs
    episode_step: wp.array[wp.int32],
    terminated: wp.array[wp.int32],
    time_out: wp.array[wp.int32],
    diverged: wp.array[wp.int32],
    done: wp.array[wp.int32],
    end_reason: wp.array[wp.int32],
    diverged_count: wp.array[int],
):
    """Advance the episode step and decide which worlds end now; launch dim num_envs.

    ``min_up_cos`` is cos(max tilt): the episode ends when ``-g_z`` of the projected gravity drops
    below it. ``done = terminated or time_out or diverged``. ``end_reason`` is 0 for a world that
    goes on, else 1 + the index in ``END_REASONS`` of the first reason that holds, checked in the
    order diverged, trunk contact, tilt, time-out.
    """
    env = wp.tid()
    step = episode_step[env] + 1
    episode_step[env] = step
    bad = int(0)
    for i in range(coord_stride):
        x = joint_q[env * coord_stride + i]
        if not wp.isfinite(x):
            bad = 1
    for i in range(dof_stride):
        v = joint_qd[env * dof_stride + i]
        limit = max_joint_speed
        if i < 6:
            limit = max_base_speed
        if not wp.isfinite(v) or wp.abs(v) > limit:
            bad = 1
    term = int(0)
    reason = int(0)
    timeout = int(0)
    if step >= max_episode_steps:
        timeout = 1
        reason = END_TIME_OUT
    if -projected_gravity[env][2] < min_up_cos:
        term = 1
        reason = END_TILT
    if use_trunk_contact != 0 and trunk_contact[env] != 0:
        term = 1
        reason = END_TRUNK_CONTACT
    if bad != 0:
        wp.atomic_add(diverged_count, 0, 1)
        term = 1
        reason = END_DIVERGED
    terminated[env] = term
    time_out[env] = timeout
    diverged[env] = bad
    d = int(0)
    if term != 0 or timeout != 0:
        d = 1
    done[env] = d
    end_reason[env] = reason


@wp.kernel
def spread_episode_steps_kernel(
    seed: int,
    max_episode_steps: int,
    # outputs
    episode_step: wp.array[wp.int32],
):
    """Set every world's episode step to a uniform draw from [0, max_episode_steps); dim num_envs.

    Used once at the start of training (legged_gym's ``init_at_random_ep_len``): worlds that all
    start at step 0 would otherwise time out, resample their commands and change terrain level in
    the same iterations, the whole batch at once.
    """
    env = wp.tid()
    rng = wp.rand_init(stream_seed(seed, 0, SITE_EPISODE_START), env)
    episode_step[env] = wp.int32(wp.randu(rng) % wp.uint32(max_episode_steps))


@wp.kernel
def reset_state_kernel(
    done: wp.array[wp.int32],
    spawn_origin: wp.array[wp.vec3],
    default_joint_pos: wp.array[float],
    spawn_height: float,
    spawn_height_jitter: float,
    xy_offset: float,
    randomize_yaw: int,
    random_orientation: int,
    joint_pos_factor: wp.vec2,
    base_lin_vel: float,
    base_ang_vel: float,
    coord_stride: int,
    dof_stride: int,
    seed: int,
    step_counter: wp.array[int],
    # outputs
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    episode_step: wp.array[wp.int32],
    world_mask: wp.array[wp.bool],
):
    """Write a fresh randomised initial state into the worlds with ``done != 0``; dim num_envs.

    Base at ``spawn_origin + (U(-o, o), U(-o, o), spawn_height + U(0, spawn_height_jitter))`` with a
    uniform yaw, or with ``random_orientation`` an orientation uniform over all rotations (Shoemake's
    method; the robot may start on its side or back); joints at the default pose times
    U(joint_pos_factor); base velocities uniform in +/- the given bounds, joint velocities zero.
    Draws for the jitter and the orientation are taken only when they are on, so that runs without
    them see the same random numbers as before. ``world_mask`` (num_envs + 1) marks the reset worlds for the solver's buffer
    reset; its last entry (the global world) stays false.
    """
    env = wp.tid()
    if done[env] == 0:
        world_mask[env] = False
        return
    world_mask[env] = True
    rng = wp.rand_init(stream_seed(seed, step_counter[0], SITE_RESET), env)
    c = env * coord_stride
    d = env * dof_stride
    origin = spawn_origin[env]
    joint_q[c + 0] = origin[0] + wp.randf(rng, -xy_offset, xy_offset)
    joint_q[c + 1] = origin[1] + wp.randf(rng, -xy_offset, xy_offset)
    joint_q[c + 2] = origin[2] + spawn_height
    if spawn_height_jitter > 0.0:
        joint_q[c + 2] += wp.randf(rng, 0.0, spawn_height_jitter)
    q = wp.quat_identity()
    if random_orientation != 0:
        u1 = wp.randf(rng)
        a = 2.0 * wp.pi * wp.randf(rng)
        b = 2.0 * wp.pi * wp.randf(rng)
        q = wp.quat(wp.sqrt(1.0 - u1) * wp.sin(a), wp.sqrt(1.0 - u1) * wp.cos(a), wp.sqrt(u1) * wp.sin(b),
                    wp.sqrt(u1) * wp.cos(b))
    else:
        yaw = float(0.0)
        if randomize_yaw != 0:
            yaw = wp.randf(rng, -wp.pi, wp.pi)
        q = wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw)
    joint_q[c + 3] = q[0]
    joint_q[c + 4] = q[1]
    joint_q[c + 5] = q[2]
    joint_q[c + 6] = q[3]
    for j in range(coord_stride - FREE_JOINT_COORDS):
        joint_q[c + FREE_JOINT_COORDS + j] = default_joint_pos[j] * wp.randf(rng, joint_pos_factor[0], joint_pos_factor[1])
    for i in range(3):
        joint_qd[d + i] = wp.randf(rng, -base_lin_vel, base_lin_vel)
        joint_qd[d + 3 + i] = wp.randf(rng, -base_ang_vel, base_ang_vel)
    for j in range(dof_stride - FREE_JOINT_DOFS):
        joint_qd[d + FREE_JOINT_DOFS + j] = 0.0
    episode_step[env] = 0


@wp.kernel
def curriculum_mask_kernel(
    done: wp.array[wp.int32],
    diverged: wp.array[wp.int32],
    # outputs
    world_mask: wp.array[wp.bool],
):
    """Mark in ``world_mask`` (num_envs + 1) the worlds whose episode ended and whose state did not
    diverge: the ones the terrain curriculum judges. A diverged world's position says nothing
    about how far it walked (a blow-up can throw it metres), so it keeps its level. Dim num_envs."""
    env = wp.tid()
    world_mask[env] = done[env] != 0 and diverged[env] == 0

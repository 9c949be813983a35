"""Joint-space PD control: actions to joint targets, targets to clipped joint torques.

The policy outputs actions a (12 per env); the joint position target is
``q_default + scale_j * ((1 - w) clip(a_t) + w clip(a_{t-1}))`` with a per-joint scale (the
released code halves the hips') and ``w`` the weight of the previous action (0: no filter; the
released code uses 0.2).
Every physics substep the torque ``tau = s * (Kp (q_target - q) - Kd qdot)`` is clipped at the
effort limit and written to Newton's ``control.joint_f`` (the solver does not clamp it). ``s`` is a
per-joint motor-strength factor (1 without randomisation); Kp and Kd are per env and joint so that
domain randomisation can scale them: at every reset they, and the delay, are drawn per env (paper
table A2), and the action history a_{t-1}, a_{t-2} starts at 0.
"""

from __future__ import annotations

import warp as wp

from .random_streams import SITE_ACTUATION, stream_seed


@wp.kernel
def actions_to_targets_kernel(
    actions: wp.array2d[float],
    actions_prev: wp.array2d[float],
    default_joint_pos: wp.array[float],
    joint_action_scale: wp.array[float],
    action_clip: float,
    previous_weight: float,
    # outputs
    joint_targets: wp.array2d[float],
):
    """Joint targets [rad] from a_t and a_{t-1} (N, 12); ``joint_action_scale`` (12,) rad per unit
    action; launch dim (num_envs, joint_count)."""
    env, j = wp.tid()
    a = wp.clamp(actions[env, j], -action_clip, action_clip)
    if previous_weight > 0.0:
        a_prev = wp.clamp(actions_prev[env, j], -action_clip, action_clip)
        a = (1.0 - previous_weight) * a + previous_weight * a_prev
    joint_targets[env, j] = default_joint_pos[j] + joint_action_scale[j] * a


@wp.kernel
def pd_torque_kernel(
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    joint_targets: wp.array2d[float],
    joint_targets_prev: wp.array2d[float],
    delay: wp.array[wp.int32],
    substep: int,
    external_force: wp.array[wp.vec3],
    external_force_left: wp.array[wp.int32],
    kp: wp.array2d[float],
    kd: wp.array2d[float],
    motor_strength: wp.array2d[float],
    effort_limit: wp.array[float],
    coord_stride: int,
    coord_offset: int,
    dof_stride: int,
    dof_offset: int,
    # outputs
    joint_f: wp.array[float],
    joint_torques: wp.array2d[float],
):
    """Clipped PD torque [N m] per actuated joint; launch dim (num_envs, joint_count).

    ``joint_q``/``joint_qd``/``joint_f`` are Newton's flat per-model arrays; world ``env`` owns
    coordinates ``[env * coord_stride, (env + 1) * coord_stride)`` and the actuated joints start at
    ``coord_offset`` (7 after a free joint) and ``dof_offset`` (6).

    System delay: during the first ``delay[env]`` substeps of a policy step (``substep`` counts
    from 0) the previous step's targets still apply.

    External disturbance: during the first ``external_force_left[env]`` substeps (what is left of
    the force's duration at the start of the policy step; the randomiser counts it down), the
    free joint's entries of ``joint_f`` get the trunk force ``external_force[env]`` [N, world
    frame, at the CoM]; otherwise they are zero. The free joint never gets a torque.
    """
    env, j = wp.tid()
    q = joint_q[env * coord_stride + coord_offset + j]
    qd = joint_qd[env * dof_stride + dof_offset + j]
    target = joint_targets[env, j]
    if substep < delay[env]:
        target = joint_targets_prev[env, j]
    tau = motor_strength[env, j] * (kp[env, j] * (target - q) - kd[env, j] * qd)
    limit = effort_limit[j]
    tau = wp.clamp(tau, -limit, limit)
    joint_f[env * dof_stride + dof_offset + j] = tau
    joint_torques[env, j] = tau
    if j == 0:
        f = wp.vec3(0.0, 0.0, 0.0)
        if substep < external_force_left[env]:
            f = external_force[env]
        for k in range(3):
            joint_f[env * dof_stride + k] = f[k]
            joint_f[env * dof_stride + 3 + k] = 0.0


@wp.kernel
def randomize_actuation_kernel(
    done: wp.array[wp.int32],
    default_joint_pos: wp.array[float],
    kp_nominal: float,
    kd_nominal: float,
    flags: wp.vec4i,
    kp_factor: wp.vec2,
    kd_factor: wp.vec2,
    strength_factor: wp.vec2,
    delay_steps: wp.vec2i,
    seed: int,
    step_counter: wp.array[int],
    # outputs
    kp: wp.array2d[float],
    kd: wp.array2d[float],
    motor_strength: wp.array2d[float],
    delay: wp.array[wp.int32],
    joint_targets_prev: wp.array2d[float],
):
    """Draw Kp, Kd, motor strength (per joint) and the delay [substeps] of reset envs; dim num_envs.

    ``flags`` = (Kp, Kd, strength, delay) switches; switched-off parts get their nominal value.
    The previous targets of a reset env are its default pose (what a zero action commands).
    """
    env = wp.tid()
    if done[env] == 0:
        return
    rng = wp.rand_init(stream_seed(seed, step_counter[0], SITE_ACTUATION), env)
    for j in range(kp.shape[1]):
        f_kp = float(1.0)
        f_kd = float(1.0)
        f_s = float(1.0)
        if flags[0] != 0:
            f_kp = wp.randf(rng, kp_factor[0], kp_factor[1])
        if flags[1] != 0:
            f_kd = wp.randf(rng, kd_factor[0], kd_factor[1])
        if flags[2] != 0:
            f_s = wp.randf(rng, strength_factor[0], strength_factor[1])
        kp[env, j] = kp_nominal * f_kp
        kd[env, j] = kd_nominal * f_kd
        motor_strength[env, j] = f_s
        joint_targets_prev[env, j] = default_joint_pos[j]
    d = int(0)
    if flags[3] != 0:
        d = wp.randi(rng, delay_steps[0], delay_steps[1] + 1)
    delay[env] = d


@wp.kernel
def shift_actions_kernel(
    actions: wp.array2d[float],
    done: wp.array[wp.int32],
    shift: int,
    # outputs
    actions_prev: wp.array2d[float],
    actions_prev2: wp.array2d[float],
):
    """a_{t-2} <- a_{t-1} <- a_t, zeroed for worlds that were just reset; dim (num_envs, 12).

    With ``shift == 0`` only the reset worlds are written (zeroed).
    """
    env, j = wp.tid()
    if done[env] != 0:
        actions_prev2[env, j] = 0.0
        actions_prev[env, j] = 0.0
    elif shift != 0:
        actions_prev2[env, j] = actions_prev[env, j]
        actions_prev[env, j] = actions[env, j]

"""Per-env base, joint and foot kinematics read from Newton's state arrays."""

from __future__ import annotations

import warp as wp

from .terrain_height import terrain_height_at

# A free joint's coordinates in ``joint_q``: position (3) and quaternion x, y, z, w (4); its
# velocities in ``joint_qd``: linear (3) and angular (3). The actuated joints follow.
FREE_JOINT_COORDS = wp.constant(7)
FREE_JOINT_DOFS = wp.constant(6)


@wp.func
def base_quat(joint_q: wp.array[float], start: int) -> wp.quat:
    """Base orientation (x, y, z, w) from a free joint's coordinates starting at ``start``."""
    return wp.normalize(wp.quat(joint_q[start + 3], joint_q[start + 4], joint_q[start + 5], joint_q[start + 6]))


@wp.kernel
def base_state_kernel(
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    coord_stride: int,
    dof_stride: int,
    # outputs
    base_pos: wp.array[wp.vec3],
    base_quat_out: wp.array[wp.quat],
    base_lin_vel_b: wp.array[wp.vec3],
    base_ang_vel_b: wp.array[wp.vec3],
    projected_gravity: wp.array[wp.vec3],
):
    """Base position [m], orientation, body-frame velocities [m/s, rad/s], gravity direction.

    Newton's free-joint velocity is (linear, angular) in the world frame; both are rotated into the
    base frame here. Launch dim num_envs.
    """
    env = wp.tid()
    c = env * coord_stride
    d = env * dof_stride
    q = base_quat(joint_q, c)
    base_pos[env] = wp.vec3(joint_q[c + 0], joint_q[c + 1], joint_q[c + 2])
    base_quat_out[env] = q
    v_w = wp.vec3(joint_qd[d + 0], joint_qd[d + 1], joint_qd[d + 2])
    w_w = wp.vec3(joint_qd[d + 3], joint_qd[d + 4], joint_qd[d + 5])
    base_lin_vel_b[env] = wp.quat_rotate_inv(q, v_w)
    base_ang_vel_b[env] = wp.quat_rotate_inv(q, w_w)
    projected_gravity[env] = wp.quat_rotate_inv(q, wp.vec3(0.0, 0.0, -1.0))


@wp.kernel
def joint_state_kernel(
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    coord_stride: int,
    dof_stride: int,
    # outputs
    joint_pos: wp.array2d[float],
    joint_vel: wp.array2d[float],
):
    """Actuated joint positions [rad] and velocities [rad/s] as (N, 12); launch dim (N, 12)."""
    env, j = wp.tid()
    joint_pos[env, j] = joint_q[env * coord_stride + FREE_JOINT_COORDS + j]
    joint_vel[env, j] = joint_qd[env * dof_stride + FREE_JOINT_DOFS + j]


@wp.kernel
def foot_state_kernel(
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    body_com: wp.array[wp.vec3],
    foot_bodies: wp.array[int],
    body_stride: int,
    base_body: int,
    foot_offset: wp.vec3,
    # outputs
    foot_pos_w: wp.array2d[wp.vec3],
    foot_pos_b: wp.array2d[wp.vec3],
    foot_vel_b: wp.array2d[wp.vec3],
):
    """Foot-centre positions and velocities; launch dim (N, 4).

    ``foot_bodies`` (4) are the per-world indices of the bodies carrying the foot spheres, which sit
    at ``foot_offset`` [m] in those bodies' frames. Newton's ``body_qd`` holds the COM linear
    velocity and the angular velocity in the world frame, so the foot velocity is
    ``v_com + w x (p_foot - p_com)``. ``foot_pos_b``/``foot_vel_b`` are relative to the base and
    expressed in the base frame [m, m/s]; ``foot_pos_w`` is in the world frame [m].
    """
    env, f = wp.tid()
    b = env * body_stride + foot_bodies[f]
    base = env * body_stride + base_body
    x = body_q[b]
    p = wp.transform_point(x, foot_offset)
    com = wp.transform_point(x, body_com[b])
    twist = body_qd[b]
    v = wp.spatial_top(twist) + wp.cross(wp.spatial_bottom(twist), p - com)
    xb = body_q[base]
    qb = wp.transform_get_rotation(xb)
    pb = wp.transform_get_translation(xb)
    base_twist = body_qd[base]
    base_com = wp.transform_point(xb, body_com[base])
    vb = wp.spatial_top(base_twist) + wp.cross(wp.spatial_bottom(base_twist), pb - base_com)
    foot_pos_w[env, f] = p
    foot_pos_b[env, f] = wp.quat_rotate_inv(qb, p - pb)
    foot_vel_b[env, f] = wp.quat_rotate_inv(qb, v - vb)


@wp.kernel
def base_height_terrain_kernel(
    heights: wp.array2d[wp.float32],
    origin_x: float,
    origin_y: float,
    inv_scale: float,
    base_pos: wp.array[wp.vec3],
    # outputs
    base_height: wp.array[float],
):
    """Base height [m] above the heightfield directly below it (bilinear); launch dim N."""
    env = wp.tid()
    p = base_pos[env]
    base_height[env] = p[2] - terrain_height_at(heights, origin_x, origin_y, inv_scale, p[0], p[1])

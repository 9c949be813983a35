"""Joint and foot kinematics kernels against NumPy rigid-body kinematics."""

import numpy as np
import warp as wp

from slr_warp.kernels import kinematics as kin
from test_observation_kernels import quat_to_matrix as rotation
from test_terrain_kernels import bilinear_reference

DEVICE = "cpu"


def test_joint_state_reads_the_actuated_slices_of_each_world():
    n, coord_stride, dof_stride = 3, 19, 18  # free base (7 coords, 6 dofs) + 12 joints per world
    rng = np.random.default_rng(0)
    q = rng.normal(size=n * coord_stride).astype(np.float32)
    qd = rng.normal(size=n * dof_stride).astype(np.float32)
    pos = wp.zeros((n, 12), dtype=float, device=DEVICE)
    vel = wp.zeros((n, 12), dtype=float, device=DEVICE)
    wp.launch(kin.joint_state_kernel, dim=(n, 12),
              inputs=[wp.array(q, device=DEVICE), wp.array(qd, device=DEVICE), coord_stride, dof_stride],
              outputs=[pos, vel], device=DEVICE)
    np.testing.assert_array_equal(pos.numpy(), q.reshape(n, coord_stride)[:, 7:])
    np.testing.assert_array_equal(vel.numpy(), qd.reshape(n, dof_stride)[:, 6:])


def test_foot_state_is_rigid_body_kinematics_in_the_base_frame():
    n, stride, base, feet = 2, 6, 1, np.array([2, 5, 0, 3])  # base and feet anywhere in the world's bodies
    offset = np.array([-0.002, 0.0, -0.213])
    rng = np.random.default_rng(1)
    quats = rng.normal(size=(n * stride, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    pos = rng.uniform(-1, 1, size=(n * stride, 3))
    lin, ang = rng.normal(size=(n * stride, 3)), rng.normal(size=(n * stride, 3)) * 3.0  # spinning bodies
    com = rng.uniform(-0.05, 0.05, size=(n * stride, 3))
    body_q = wp.array(np.concatenate([pos, quats], 1).astype(np.float32), dtype=wp.transform, device=DEVICE)
    body_qd = wp.array(np.concatenate([lin, ang], 1).astype(np.float32), dtype=wp.spatial_vector, device=DEVICE)
    outs = [wp.zeros((n, 4), dtype=wp.vec3, device=DEVICE) for _ in range(3)]
    wp.launch(kin.foot_state_kernel, dim=(n, 4),
              inputs=[body_q, body_qd, wp.array(com.astype(np.float32), dtype=wp.vec3, device=DEVICE),
                      wp.array(feet.astype(np.int32), dtype=int, device=DEVICE), stride, base, wp.vec3(*offset)],
              outputs=outs, device=DEVICE)
    foot_w, foot_b, vel_b = (o.numpy() for o in outs)
    for e in range(n):
        k = e * stride + base
        rb = rotation(quats[k])
        v_base = lin[k] + np.cross(ang[k], pos[k] - (rb @ com[k] + pos[k]))  # velocity of the base origin
        for f, body in enumerate(feet):
            i = e * stride + body
            r = rotation(quats[i])
            p = r @ offset + pos[i]
            v = lin[i] + np.cross(ang[i], p - (r @ com[i] + pos[i]))  # v_com + w x (p - com)
            np.testing.assert_allclose(foot_w[e, f], p, atol=1e-5)
            np.testing.assert_allclose(foot_b[e, f], rb.T @ (p - pos[k]), atol=1e-5)
            np.testing.assert_allclose(vel_b[e, f], rb.T @ (v - v_base), atol=1e-4)


def test_base_height_is_measured_from_the_terrain_below():
    rng = np.random.default_rng(2)
    heights = rng.uniform(-0.3, 0.3, size=(6, 9)).astype(np.float32)
    origin, scale = (-0.7, 0.4), 0.2
    base = np.array([[0.13, 0.95, 0.41], [0.9, 1.37, 0.3], [-5.0, 9.0, 0.5]], np.float32)  # last: off the grid
    out = wp.zeros(3, dtype=float, device=DEVICE)
    wp.launch(kin.base_height_terrain_kernel, dim=3,
              inputs=[wp.array(heights, dtype=wp.float32, device=DEVICE), origin[0], origin[1], 1.0 / scale,
                      wp.array(base, dtype=wp.vec3, device=DEVICE)], outputs=[out], device=DEVICE)
    expected = [z - bilinear_reference(heights, origin, scale, x, y) for x, y, z in base]
    np.testing.assert_allclose(out.numpy(), expected, atol=1e-5)

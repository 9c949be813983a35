"""PD control kernels against a NumPy re-computation."""

import numpy as np
import warp as wp

from slr_warp.kernels import pd_control as pd_k

N, J, COORD, DOF = 3, 12, 19, 18


def targets(actions, actions_prev, default, scale, clip, weight):
    out = wp.zeros(actions.shape, dtype=float, device="cpu")
    wp.launch(
        pd_k.actions_to_targets_kernel, dim=actions.shape,
        inputs=[wp.array(actions, device="cpu"), wp.array(actions_prev, device="cpu"),
                wp.array(default, device="cpu"), wp.array(scale, device="cpu"), clip, weight],
        outputs=[out], device="cpu",
    )
    return out.numpy()


def test_actions_to_targets_matches_numpy():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-150, 150, (N, J)).astype(np.float32)
    actions_prev = rng.uniform(-150, 150, (N, J)).astype(np.float32)
    default = rng.uniform(-1, 1, J).astype(np.float32)
    uniform = np.full(J, 0.25, np.float32)
    np.testing.assert_allclose(
        targets(actions, actions_prev, default, uniform, 100.0, 0.0),
        default + 0.25 * np.clip(actions, -100, 100), rtol=1e-6,
    )
    # the released code's control: hips at half scale, 0.8 a_t + 0.2 a_(t-1), both clipped first
    scale = np.tile(np.array([0.125, 0.25, 0.25], np.float32), 4)
    expected = default + scale * (0.8 * np.clip(actions, -100, 100) + 0.2 * np.clip(actions_prev, -100, 100))
    np.testing.assert_allclose(
        targets(actions, actions_prev, default, scale, 100.0, 0.2), expected, rtol=1e-5, atol=1e-6
    )
    # hand-worked: a_t = 1, a_(t-1) = -1 on a hip -> 0.1 + 0.125 * (0.8 - 0.2) = 0.175
    ones = np.ones((1, J), np.float32)
    one = targets(ones, -ones, np.full(J, 0.1, np.float32), scale, 100.0, 0.2)
    assert abs(one[0, 0] - 0.175) < 1e-6 and abs(one[0, 1] - 0.25) < 1e-6


def test_pd_torque_with_clipping_matches_numpy():
    rng = np.random.default_rng(1)
    joint_q = rng.uniform(-2, 2, N * COORD).astype(np.float32)
    joint_qd = rng.uniform(-20, 20, N * DOF).astype(np.float32)
    targets = rng.uniform(-2, 2, (N, J)).astype(np.float32)
    kp = rng.uniform(16, 24, (N, J)).astype(np.float32)
    kd = rng.uniform(0.4, 0.6, (N, J)).astype(np.float32)
    strength = rng.uniform(0.8, 1.2, (N, J)).astype(np.float32)
    limit = np.array([23.7, 23.7, 45.43] * 4, dtype=np.float32)
    joint_f = wp.full(N * DOF, 7.0, dtype=float, device="cpu")
    torques = wp.zeros((N, J), dtype=float, device="cpu")
    force = rng.uniform(-30, 30, (N, 3)).astype(np.float32)
    left = wp.array(np.array([1, 0, 3], np.int32), dtype=wp.int32)
    wp.launch(
        pd_k.pd_torque_kernel, dim=(N, J),
        inputs=[wp.array(joint_q), wp.array(joint_qd), wp.array(targets), wp.zeros((N, J), dtype=float),
                wp.zeros(N, dtype=wp.int32), 0, wp.array(force, dtype=wp.vec3), left]
        + [wp.array(a, device="cpu") for a in (kp, kd, strength, limit)] + [COORD, 7, DOF, 6],
        outputs=[joint_f, torques], device="cpu",
    )
    q = joint_q.reshape(N, COORD)[:, 7:]
    qd = joint_qd.reshape(N, DOF)[:, 6:]
    raw = strength * (kp * (targets - q) - kd * qd)
    expected = np.clip(raw, -limit, limit)
    assert (np.abs(raw) > limit).any(), "test data must exercise the clipping"
    np.testing.assert_allclose(torques.numpy(), expected, rtol=1e-5, atol=1e-5)
    f = joint_f.numpy().reshape(N, DOF)
    np.testing.assert_allclose(f[:, 6:], expected, rtol=1e-5, atol=1e-5)
    # the free joint's entries carry the external force at the trunk while it still acts, and no torque
    np.testing.assert_allclose(f[[0, 2], :3], force[[0, 2]], rtol=1e-6)
    np.testing.assert_array_equal(f[1, :3], 0.0)
    np.testing.assert_array_equal(f[:, 3:6], 0.0)


def test_pd_torque_hand_worked():
    # Kp 20 * (0.5 - 0.2) - Kd 0.5 * 2.0 = 6 - 1 = 5 N m; strength 1.2 -> 6 N m.
    joint_q = np.zeros(COORD, np.float32)
    joint_q[7] = 0.2
    joint_qd = np.zeros(DOF, np.float32)
    joint_qd[6] = 2.0
    targets = np.zeros((1, J), np.float32)
    targets[0, 0] = 0.5
    ones = np.ones((1, J), np.float32)
    torques = wp.zeros((1, J), dtype=float, device="cpu")
    joint_f = wp.zeros(DOF, dtype=float, device="cpu")
    wp.launch(
        pd_k.pd_torque_kernel, dim=(1, J),
        inputs=[wp.array(joint_q), wp.array(joint_qd), wp.array(targets), wp.zeros((1, J), dtype=float),
                wp.zeros(1, dtype=wp.int32), 0, wp.zeros(1, dtype=wp.vec3), wp.zeros(1, dtype=wp.int32), wp.array(20 * ones),
                wp.array(0.5 * ones), wp.array(1.2 * ones), wp.array(np.full(J, 100.0, np.float32)), COORD, 7, DOF, 6],
        outputs=[joint_f, torques], device="cpu",
    )
    assert abs(torques.numpy()[0, 0] - 6.0) < 1e-5


def test_delay_holds_previous_targets_for_delay_substeps():
    # env 0 delay 0, env 1 delay 2, env 2 delay 4 (whole policy step); q = qd = 0, Kp 1, Kd 0:
    # tau = target, so the applied target is read off the torque.
    n = 3
    new = np.full((n, J), 2.0, np.float32)
    old = np.full((n, J), -1.0, np.float32)
    delay = np.array([0, 2, 4], np.int32)
    applied = []
    for substep in range(4):
        torques = wp.zeros((n, J), dtype=float)
        wp.launch(
            pd_k.pd_torque_kernel, dim=(n, J),
            inputs=[wp.zeros(n * COORD, dtype=float), wp.zeros(n * DOF, dtype=float), wp.array(new), wp.array(old),
                    wp.array(delay, dtype=wp.int32), substep, wp.zeros(n, dtype=wp.vec3), wp.zeros(n, dtype=wp.int32),
                    wp.array(np.ones((n, J), np.float32)), wp.zeros((n, J), dtype=float),
                    wp.array(np.ones((n, J), np.float32)), wp.array(np.full(J, 100.0, np.float32)), COORD, 7, DOF, 6],
            outputs=[wp.zeros(n * DOF, dtype=float), torques], device="cpu",
        )
        applied.append(torques.numpy()[:, 0].copy())
    applied = np.array(applied)  # (substep, env)
    np.testing.assert_array_equal(applied[:, 0], [2, 2, 2, 2])
    np.testing.assert_array_equal(applied[:, 1], [-1, -1, 2, 2])
    np.testing.assert_array_equal(applied[:, 2], [-1, -1, -1, -1])


def test_external_force_acts_for_its_substeps_then_stops():
    # env 0: force for 1 substep, env 1: for 3, env 2: none; four substeps of one policy step
    n = 3
    force = np.array([[10.0, -20.0, 30.0]] * n, np.float32)
    left = wp.array(np.array([1, 3, 0], np.int32), dtype=wp.int32)
    seen = []
    for substep in range(4):
        joint_f = wp.zeros(n * DOF, dtype=float)
        wp.launch(
            pd_k.pd_torque_kernel, dim=(n, J),
            inputs=[wp.zeros(n * COORD, dtype=float), wp.zeros(n * DOF, dtype=float), wp.zeros((n, J), dtype=float),
                    wp.zeros((n, J), dtype=float), wp.zeros(n, dtype=wp.int32), substep, wp.array(force, dtype=wp.vec3), left,
                    wp.array(np.ones((n, J), np.float32)), wp.zeros((n, J), dtype=float),
                    wp.array(np.ones((n, J), np.float32)), wp.array(np.full(J, 100.0, np.float32)), COORD, 7, DOF, 6],
            outputs=[joint_f, wp.zeros((n, J), dtype=float)], device="cpu",
        )
        seen.append(joint_f.numpy().reshape(n, DOF)[:, 2].copy())
    seen = np.array(seen)  # (substep, env): the z force
    np.testing.assert_array_equal(seen[:, 0], [30, 0, 0, 0])
    np.testing.assert_array_equal(seen[:, 1], [30, 30, 30, 0])
    np.testing.assert_array_equal(seen[:, 2], [0, 0, 0, 0])
    np.testing.assert_array_equal(left.numpy(), [1, 3, 0])  # read, not counted down (the randomiser does)


def test_shift_actions():
    a = np.arange(24, dtype=np.float32).reshape(2, 12)
    prev = wp.array(np.full((2, 12), 5.0, np.float32))
    prev2 = wp.array(np.full((2, 12), 3.0, np.float32))
    wp.launch(pd_k.shift_actions_kernel, dim=(2, 12),
              inputs=[wp.array(a), wp.array(np.array([0, 1], np.int32), dtype=wp.int32), 1],
              outputs=[prev, prev2], device="cpu")
    np.testing.assert_array_equal(prev.numpy()[0], a[0])
    np.testing.assert_array_equal(prev2.numpy()[0], 5.0)
    np.testing.assert_array_equal(prev.numpy()[1], 0.0)
    np.testing.assert_array_equal(prev2.numpy()[1], 0.0)


def test_shift_zero_only_zeroes_the_reset_worlds():
    a = np.arange(36, dtype=np.float32).reshape(3, 12)
    prev = wp.array(np.full((3, 12), 5.0, np.float32))
    prev2 = wp.array(np.full((3, 12), 3.0, np.float32))
    wp.launch(pd_k.shift_actions_kernel, dim=(3, 12),
              inputs=[wp.array(a), wp.array(np.array([0, 1, 0], np.int32), dtype=wp.int32), 0],
              outputs=[prev, prev2], device="cpu")
    np.testing.assert_array_equal(prev.numpy()[[0, 2]], 5.0)  # untouched: no shift on a reset call
    np.testing.assert_array_equal(prev2.numpy()[[0, 2]], 3.0)
    np.testing.assert_array_equal(prev.numpy()[1], 0.0)
    np.testing.assert_array_equal(prev2.numpy()[1], 0.0)

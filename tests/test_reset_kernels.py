"""Termination, divergence and reset kernels against hand-made states."""

import math

import numpy as np
import warp as wp

from slr_warp.kernels import resets as reset_k

COORD, DOF = 19, 18


def standing(n):
    q = np.zeros((n, COORD), np.float32)
    q[:, 2] = 0.3
    q[:, 6] = 1.0
    return q


def terminate(joint_q, joint_qd, gravity, contact, steps, max_steps=10, use_contact=1):
    n = len(steps)
    outs = [wp.array(np.array(steps, np.int32), dtype=wp.int32)] + [wp.zeros(n, dtype=wp.int32) for _ in range(5)]
    count = wp.zeros(1, dtype=int)
    wp.launch(
        reset_k.termination_kernel, dim=n,
        inputs=[
            wp.array(joint_q.ravel()), wp.array(joint_qd.ravel()), COORD, DOF,
            wp.array(gravity, dtype=wp.vec3), wp.array(np.array(contact, np.int32), dtype=wp.int32), use_contact,
            math.cos(1.0), 1000.0, 100.0, max_steps,
        ],
        outputs=outs + [count], device="cpu",
    )
    step, term, timeout, diverged, done, reason = (o.numpy() for o in outs)
    return step, term, timeout, diverged, done, reason, int(count.numpy()[0])


def test_terminations_time_outs_and_divergence():
    n = 6
    q = standing(n)
    qd = np.zeros((n, DOF), np.float32)
    g = np.tile([0.0, 0.0, -1.0], (n, 1)).astype(np.float32)
    # env 1: tilted by 1.2 rad > 1.0 rad limit; env 2: trunk contact; env 3: last step of the episode;
    # env 4: NaN in a joint coordinate; env 5: joint speed 2000 rad/s.
    g[1] = [math.sin(1.2), 0.0, -math.cos(1.2)]
    q[4, 10] = np.nan
    qd[5, 8] = 2000.0
    contact = [0, 0, 1, 0, 0, 0]
    steps = [3, 3, 3, 9, 3, 3]
    step, term, timeout, diverged, done, reason, count = terminate(q, qd, g, contact, steps)
    np.testing.assert_array_equal(step, [4, 4, 4, 10, 4, 4])
    np.testing.assert_array_equal(term, [0, 1, 1, 0, 1, 1])
    np.testing.assert_array_equal(timeout, [0, 0, 0, 1, 0, 0])
    np.testing.assert_array_equal(diverged, [0, 0, 0, 0, 1, 1])
    np.testing.assert_array_equal(done, [0, 1, 1, 1, 1, 1])
    # 0 goes on, else 1 + the index in END_REASONS
    assert reset_k.END_REASONS == ("time_out", "trunk_contact", "tilt", "diverged")
    np.testing.assert_array_equal(reason, [0, 3, 2, 1, 4, 4])
    assert count == 2


def test_end_reason_takes_the_first_of_diverged_trunk_tilt_time_out():
    n = 4
    q = standing(n)
    qd = np.zeros((n, DOF), np.float32)
    tilted = [math.sin(1.2), 0.0, -math.cos(1.2)]
    g = np.array([tilted, tilted, tilted, [0.0, 0.0, -1.0]], np.float32)
    qd[0, 8] = 2000.0  # env 0: diverged, on trunk contact, tilted, last step
    contact = [1, 1, 0, 0]  # env 1: trunk contact, tilted, last step; env 2: tilted, last step
    steps = [9, 9, 9, 9]  # env 3: last step only
    *_, done, reason, _ = terminate(q, qd, g, contact, steps)
    np.testing.assert_array_equal(done, [1, 1, 1, 1])
    np.testing.assert_array_equal(reason, [4, 2, 3, 1])


def test_trunk_contact_can_be_switched_off():
    q = standing(1)
    *_, done, reason, _ = terminate(q, np.zeros((1, DOF), np.float32), np.array([[0, 0, -1.0]], np.float32), [1], [0],
                                    use_contact=0)
    assert done[0] == 0 and reason[0] == 0


def run_reset(done, origin, counter=0, seed=1, factor=(0.5, 1.5), lin_vel=0.5, ang_vel=0.5):
    n = len(done)
    joint_q = wp.array(np.full(n * COORD, 9.0, np.float32))
    joint_qd = wp.array(np.full(n * DOF, 9.0, np.float32))
    steps = wp.array(np.full(n, 77, np.int32), dtype=wp.int32)
    mask = wp.zeros(n + 1, dtype=wp.bool)
    default = np.array([0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 1.0, -1.5, -0.1, 1.0, -1.5], np.float32)
    wp.launch(
        reset_k.reset_state_kernel, dim=n,
        inputs=[
            wp.array(np.array(done, np.int32), dtype=wp.int32), wp.array(origin, dtype=wp.vec3), wp.array(default),
            0.42, 0.0, 1.0, 1, 0, wp.vec2(*factor), lin_vel, ang_vel, COORD, DOF, seed, wp.array([counter], dtype=int),
        ],
        outputs=[joint_q, joint_qd, steps, mask], device="cpu",
    )
    return (joint_q.numpy().reshape(n, COORD).copy(), joint_qd.numpy().reshape(n, DOF).copy(),
            steps.numpy().copy(), mask.numpy().copy(), default)


def test_reset_touches_only_done_worlds_and_samples_in_ranges():
    n = 64
    done = np.zeros(n, np.int32)
    done[::2] = 1
    origin = np.random.default_rng(0).uniform(-5, 5, (n, 3)).astype(np.float32)
    q, qd, steps, mask, default = run_reset(done, origin, lin_vel=0.5, ang_vel=0.1)
    r = done == 1
    assert np.all(q[~r] == 9.0) and np.all(qd[~r] == 9.0) and np.all(steps[~r] == 77)
    assert np.all(steps[r] == 0)
    np.testing.assert_array_equal(mask[:n], r)
    assert not mask[n]
    assert np.all(np.abs(q[r, :2] - origin[r, :2]) <= 1.0)
    np.testing.assert_allclose(q[r, 2], origin[r, 2] + 0.42, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(q[r, 3:7], axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(q[r, 3:5], 0.0, atol=1e-7)  # yaw only
    ratio = q[r, 7:] / default
    assert ratio.min() >= 0.5 and ratio.max() <= 1.5
    assert ratio.min() < 0.6 and ratio.max() > 1.4  # covers the range
    assert len(np.unique(ratio.round(5))) > 0.9 * ratio.size  # independent draws per joint
    # linear base velocity (first three) in +-0.5 m/s, angular (next three) in +-0.1 rad/s, joints at rest
    assert np.all(np.abs(qd[r, :3]) <= 0.5) and np.all(np.abs(qd[r, 3:6]) <= 0.1) and np.all(qd[r, 6:] == 0.0)
    # the draws cover their ranges: offsets in +-1 m, yaw in +-pi, base velocities in their bounds
    offset = q[r, :2] - origin[r, :2]
    assert offset.min() < -0.7 and offset.max() > 0.7
    yaw = 2.0 * np.arctan2(q[r, 5], q[r, 6])
    yaw = (yaw + np.pi) % (2 * np.pi) - np.pi
    assert yaw.min() < -2.0 and yaw.max() > 2.0
    assert qd[r, :3].min() < -0.35 and qd[r, :3].max() > 0.35
    assert qd[r, 3:6].min() < -0.07 and qd[r, 3:6].max() > 0.07


def test_reset_draws_are_reproducible():
    done = np.ones(8, np.int32)
    origin = np.zeros((8, 3), np.float32)
    a = run_reset(done, origin)[0]
    b = run_reset(done, origin)[0]
    c = run_reset(done, origin, seed=2)[0]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_base_speed_has_its_own_limit():
    # max_base_speed 100 m/s applies to the 6 base dofs, max_joint_speed 1000 rad/s to the joints:
    # 150 m/s on the base diverges, 150 rad/s on a joint does not, 999 rad/s on a joint does not either
    q = standing(4)
    qd = np.zeros((4, DOF), np.float32)
    qd[0, 2] = 150.0  # base vz
    qd[1, 4] = -150.0  # base angular velocity
    qd[2, 6] = 150.0  # first joint
    qd[3, 17] = 999.0  # last joint
    g = np.tile([0.0, 0.0, -1.0], (4, 1)).astype(np.float32)
    _, _, _, diverged, done, _, count = terminate(q, qd, g, [0] * 4, [3] * 4)
    np.testing.assert_array_equal(diverged, [1, 1, 0, 0])
    np.testing.assert_array_equal(done, [1, 1, 0, 0])
    assert count == 2


def test_curriculum_mask_marks_the_done_worlds_but_not_the_diverged_and_leaves_the_global_one():
    done = np.array([0, 3, 1, 0, -1, 1], np.int32)  # any non-zero reason counts as done
    diverged = np.array([0, 0, 0, 1, 0, 1], np.int32)  # the last world ended because it diverged
    mask = wp.array(np.array([True, False, False, True, False, True, True]), dtype=wp.bool)
    wp.launch(reset_k.curriculum_mask_kernel, dim=done.size,
              inputs=[wp.array(done, dtype=wp.int32), wp.array(diverged, dtype=wp.int32)], outputs=[mask], device="cpu")
    np.testing.assert_array_equal(mask.numpy(), [False, True, True, False, True, False, True])  # last: not written


def spread(n, seed, max_steps):
    steps = wp.zeros(n, dtype=wp.int32, device="cpu")
    wp.launch(reset_k.spread_episode_steps_kernel, dim=n, inputs=[seed, max_steps], outputs=[steps], device="cpu")
    return steps.numpy()


def test_spread_episode_steps_are_uniform_reproducible_and_per_world():
    n, max_steps = 20000, 50
    steps = spread(n, 7, max_steps)
    assert steps.min() >= 0 and steps.max() < max_steps
    counts = np.bincount(steps, minlength=max_steps)
    expected = n / max_steps
    chi2 = float(((counts - expected) ** 2 / expected).sum())
    assert chi2 < 100.0  # 49 degrees of freedom: the 99.99th percentile is ~95
    np.testing.assert_array_equal(spread(n, 7, max_steps), steps)
    assert (spread(n, 8, max_steps) != steps).mean() > 0.9  # another seed, other draws
    np.testing.assert_array_equal(spread(100, 7, max_steps), steps[:100])  # a world's draw ignores the count
    assert not spread(64, 7, 1).any()  # one-step episodes: every world at step 0


def test_random_orientation_is_uniform_over_rotations_and_height_jitter_in_range():
    n = 4000
    done = np.ones(n, np.int32)
    origin = np.zeros((n, 3), np.float32)
    joint_q = wp.array(np.zeros(n * COORD, np.float32))
    joint_qd = wp.array(np.zeros(n * DOF, np.float32))
    default = np.full(12, 0.5, np.float32)
    wp.launch(
        reset_k.reset_state_kernel, dim=n,
        inputs=[
            wp.array(done, dtype=wp.int32), wp.array(origin, dtype=wp.vec3), wp.array(default),
            0.42, 0.2, 1.0, 1, 1, wp.vec2(0.5, 1.5), 0.5, 0.5, COORD, DOF, 3, wp.array([0], dtype=int),
        ],
        outputs=[joint_q, joint_qd, wp.zeros(n, dtype=wp.int32), wp.zeros(n + 1, dtype=wp.bool)], device="cpu",
    )
    q = joint_q.numpy().reshape(n, COORD)
    h = q[:, 2] - 0.42
    assert h.min() >= 0.0 and h.max() <= 0.2 + 1e-6 and h.min() < 0.01 and h.max() > 0.19
    quat = q[:, 3:7].astype(np.float64)  # x, y, z, w
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-5)
    x, y, z, w = quat.T
    # For rotations uniform over SO(3), each column of the rotation matrix is uniform on the sphere:
    # its z component (body z . world z for the third column) is uniform on [-1, 1] (Archimedes).
    up = 1.0 - 2.0 * (x * x + y * y)  # R[2, 2]
    fwd_z = 2.0 * (x * z - w * y)  # R[2, 0], the body x axis' world height
    for c in (up, fwd_z):
        counts, _ = np.histogram(c, bins=10, range=(-1.0, 1.0))
        assert counts.min() > 0.8 * n / 10 and counts.max() < 1.2 * n / 10
    assert np.mean(up < 0.0) > 0.45  # about half start upside down
    # yaw (heading of the body x axis) uniform too
    heading = np.arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))
    counts, _ = np.histogram(heading, bins=8, range=(-np.pi, np.pi))
    assert counts.min() > 0.8 * n / 8 and counts.max() < 1.2 * n / 8

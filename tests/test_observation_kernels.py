"""Base state (``kernels/kinematics``, the observation's input), observation and history kernels against
NumPy re-computations."""

import numpy as np
import warp as wp

from slr_warp.envs.config import EnvConfig
from slr_warp.envs.observations import observation_scales
from slr_warp.kernels import kinematics as kin_k
from slr_warp.kernels import observations as obs_k
from slr_warp.kernels import random_streams as rs_k

N, H, D, COORD, DOF = 4, 10, 45, 19, 18


def quat_to_matrix(q):
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def random_state(rng):
    joint_q = rng.uniform(-1, 1, (N, COORD)).astype(np.float32)
    quats = rng.normal(size=(N, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    joint_q[:, 3:7] = quats
    joint_qd = rng.uniform(-3, 3, (N, DOF)).astype(np.float32)
    return joint_q, joint_qd


def run_base_state(joint_q, joint_qd):
    outs = [wp.zeros(N, dtype=t, device="cpu") for t in (wp.vec3, wp.quat, wp.vec3, wp.vec3, wp.vec3)]
    wp.launch(
        kin_k.base_state_kernel, dim=N,
        inputs=[wp.array(joint_q.ravel()), wp.array(joint_qd.ravel()), COORD, DOF], outputs=outs, device="cpu",
    )
    return [o.numpy() for o in outs]


def test_base_state_rotates_into_body_frame():
    rng = np.random.default_rng(0)
    joint_q, joint_qd = random_state(rng)
    pos, quat, lin_b, ang_b, grav = run_base_state(joint_q, joint_qd)
    for i in range(N):
        r = quat_to_matrix(joint_q[i, 3:7])
        np.testing.assert_allclose(pos[i], joint_q[i, :3], atol=1e-6)
        np.testing.assert_allclose(lin_b[i], r.T @ joint_qd[i, :3], atol=1e-5)
        np.testing.assert_allclose(ang_b[i], r.T @ joint_qd[i, 3:6], atol=1e-5)
        np.testing.assert_allclose(grav[i], r.T @ np.array([0, 0, -1.0]), atol=1e-5)


def test_upright_base_sees_gravity_down():
    joint_q = np.zeros((N, COORD), np.float32)
    joint_q[:, 6] = 1.0
    _, _, _, _, grav = run_base_state(joint_q, np.zeros((N, DOF), np.float32))
    np.testing.assert_allclose(grav, np.tile([0, 0, -1.0], (N, 1)), atol=1e-7)


def run_observation(joint_q, joint_qd, commands, last_actions, default, add_noise, counter=0, mask=None, only=0,
                    clip=100.0):
    cfg = EnvConfig()
    scales, noise = observation_scales(cfg)
    _, _, _, ang_b, grav = run_base_state(joint_q, joint_qd)
    obs = wp.full((N, D), -7.0, dtype=float, device="cpu")
    mask = np.ones(N, np.int32) if mask is None else mask
    wp.launch(
        obs_k.observation_kernel, dim=(N, D),
        inputs=[
            wp.array(ang_b, dtype=wp.vec3), wp.array(grav, dtype=wp.vec3), wp.array(commands, dtype=wp.vec3),
            wp.array(joint_q.ravel()), wp.array(joint_qd.ravel()), wp.array(default), wp.array(last_actions),
            COORD, DOF, wp.array(scales), wp.array(noise), int(add_noise), clip, 3,
            wp.array([counter], dtype=int), wp.array(mask, dtype=wp.int32), only,
        ],
        outputs=[obs], device="cpu",
    )
    return obs.numpy(), ang_b, grav, noise


def test_observation_layout_and_scales():
    rng = np.random.default_rng(1)
    joint_q, joint_qd = random_state(rng)
    commands = rng.uniform(-1, 1, (N, 3)).astype(np.float32)
    last = rng.uniform(-1, 1, (N, 12)).astype(np.float32)
    default = rng.uniform(-1, 1, 12).astype(np.float32)
    obs, ang_b, grav, _ = run_observation(joint_q, joint_qd, commands, last, default, add_noise=False)
    expected = np.concatenate([
        0.25 * ang_b, grav, commands * np.array([2.0, 2.0, 0.25]),
        joint_q[:, 7:] - default, 0.05 * joint_qd[:, 6:], last,
    ], axis=1)
    np.testing.assert_allclose(obs, expected, rtol=1e-5, atol=1e-6)


def test_observation_is_clipped_symmetrically():
    rng = np.random.default_rng(4)
    joint_q, joint_qd = random_state(rng)
    commands = rng.uniform(-1, 1, (N, 3)).astype(np.float32)
    last = rng.uniform(-3, 3, (N, 12)).astype(np.float32)
    default = np.zeros(12, np.float32)
    free, *_ = run_observation(joint_q, joint_qd, commands, last, default, add_noise=False)
    clipped, *_ = run_observation(joint_q, joint_qd, commands, last, default, add_noise=False, clip=0.5)
    assert (np.abs(free) > 0.5).sum() > N * 10  # the clip bites on many entries, both signs
    assert (free > 0.5).any() and (free < -0.5).any()
    np.testing.assert_allclose(clipped, np.clip(free, -0.5, 0.5), atol=1e-7)


def test_observation_noise_is_bounded_and_varies():
    rng = np.random.default_rng(2)
    joint_q, joint_qd = random_state(rng)
    commands = np.zeros((N, 3), np.float32)
    last = np.zeros((N, 12), np.float32)
    default = np.zeros(12, np.float32)
    clean, *_ = run_observation(joint_q, joint_qd, commands, last, default, add_noise=False)
    noisy_a, _, _, amp = run_observation(joint_q, joint_qd, commands, last, default, add_noise=True, counter=0)
    noisy_b, *_ = run_observation(joint_q, joint_qd, commands, last, default, add_noise=True, counter=1)
    diff = noisy_a - clean
    assert np.all(np.abs(diff) <= amp + 1e-6)
    # every noisy dimension actually gets noise, and a different draw each step
    assert np.all(np.abs(diff[:, amp > 0]) > 0)
    assert np.all(diff[:, amp == 0] == 0)
    assert not np.allclose(noisy_a, noisy_b)
    # the amplitudes of the released code, in scaled units (ang vel, gravity, commands, joint pos,
    # joint vel, last actions), written out here rather than read from the config
    paper = np.concatenate([np.full(3, 0.2), np.full(3, 0.05), np.zeros(3), np.full(12, 0.01), np.full(12, 0.075),
                            np.zeros(12)])
    np.testing.assert_allclose(amp, paper, rtol=1e-6)
    # uniform in [-a, a] per dimension: over 100 steps x 4 envs, mean ~ 0 and std ~ a / sqrt(3)
    draws = np.stack([run_observation(joint_q, joint_qd, commands, last, default, add_noise=True, counter=c)[0] - clean
                      for c in range(100)]).reshape(-1, D)
    noisy = paper > 0
    scaled = draws[:, noisy] / paper[noisy]
    assert np.all(np.abs(scaled) <= 1.0 + 1e-4)
    assert np.all(np.abs(scaled.mean(axis=0)) < 0.15)  # 400 draws: the mean's std is 0.029
    np.testing.assert_allclose(scaled.std(axis=0), 1.0 / np.sqrt(3.0), rtol=0.15)


def test_observation_only_masked_leaves_others():
    rng = np.random.default_rng(3)
    joint_q, joint_qd = random_state(rng)
    mask = np.array([1, 0, 1, 0], np.int32)
    inputs = (joint_q, joint_qd, np.zeros((N, 3), np.float32), np.zeros((N, 12), np.float32), np.zeros(12, np.float32))
    obs, *_ = run_observation(*inputs, add_noise=False, mask=mask, only=1)
    full, *_ = run_observation(*inputs, add_noise=False)  # every env, checked by the layout test above
    assert np.all(obs[mask == 0] == -7.0)
    np.testing.assert_array_equal(obs[mask == 1], full[mask == 1])


def push(history, obs, fill, only_fill=0):
    wp.launch(obs_k.history_push_kernel, dim=(N, D),
              inputs=[wp.array(obs), wp.array(fill, dtype=wp.int32), only_fill], outputs=[history], device="cpu")


def test_history_oldest_to_newest_and_reset_fill():
    history = wp.zeros((N, H, D), dtype=float, device="cpu")
    frames = [(np.full((N, D), float(t)) + np.arange(N)[:, None] * 100).astype(np.float32) for t in range(13)]
    push(history, frames[0], np.ones(N, np.int32))  # reset: all rows = frame 0
    np.testing.assert_array_equal(history.numpy(), np.repeat(frames[0][:, None], H, axis=1))
    for t in range(1, 13):
        push(history, frames[t], np.zeros(N, np.int32))
    h = history.numpy().copy()
    # after 12 pushes on top of the fill: rows hold frames 3..12, oldest first
    for row in range(H):
        np.testing.assert_array_equal(h[:, row], frames[3 + row])
    # env 2 resets: only it is refilled with the new observation
    new = np.full((N, D), 55.0, np.float32)
    push(history, new, np.array([0, 0, 1, 0], np.int32))
    h2 = history.numpy()
    np.testing.assert_array_equal(h2[2], np.full((H, D), 55.0))
    np.testing.assert_array_equal(h2[0, :-1], h[0, 1:])
    np.testing.assert_array_equal(h2[0, -1], new[0])


def test_history_only_fill_leaves_other_envs():
    history = wp.array(np.random.default_rng(4).normal(size=(N, H, D)).astype(np.float32), device="cpu")
    before = history.numpy().copy()
    push(history, np.ones((N, D), np.float32), np.array([1, 0, 0, 0], np.int32), only_fill=1)
    after = history.numpy()
    np.testing.assert_array_equal(after[1:], before[1:])
    np.testing.assert_array_equal(after[0], np.ones((H, D)))


def test_commands_set_between_steps_reach_o_t_and_the_newest_history_row_or_every_row_at_step_0():
    rng = np.random.default_rng(5)
    obs0 = rng.normal(size=(N, D)).astype(np.float32)
    hist0 = rng.normal(size=(N, H, D)).astype(np.float32)
    commands = rng.uniform(-1, 1, (N, 3)).astype(np.float32)
    mask, episode_step = np.array([1, 1, 0, 1], np.int32), np.array([5, 0, 0, 1], np.int32)
    obs, history = wp.array(obs0), wp.array(hist0)
    wp.launch(obs_k.command_block_kernel, dim=N,
              inputs=[wp.array(commands, dtype=wp.vec3), wp.array(mask, dtype=wp.int32),
                      wp.array(episode_step, dtype=wp.int32), 2.0, 0.25], outputs=[obs, history], device="cpu")
    scaled = commands * np.array([2.0, 2.0, 0.25], np.float32)
    block = obs_k.OBS_SLICES["commands"]
    want_obs, want_hist = obs0.copy(), hist0.copy()
    for env in np.flatnonzero(mask):
        want_obs[env, block] = scaled[env]
        rows = slice(0, H) if episode_step[env] == 0 else slice(H - 1, H)
        want_hist[env, rows, block] = scaled[env]
    np.testing.assert_array_equal(obs.numpy(), want_obs)
    np.testing.assert_array_equal(history.numpy(), want_hist)


def test_step_counter_advances_by_one_per_launch():
    counter = wp.array([41], dtype=int, device="cpu")
    for _ in range(3):
        wp.launch(rs_k.advance_counter_kernel, dim=1, outputs=[counter], device="cpu")
    assert counter.numpy()[0] == 44

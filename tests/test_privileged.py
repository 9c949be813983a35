"""Privileged quantities: kernel against NumPy, and the env's feet on the ground."""

import dataclasses

import numpy as np
import torch
import warp as wp

from slr_warp.envs.config import go2_env, go2_eval_env
from slr_warp.envs.go2_env import Go2Env
from slr_warp.kernels import contacts as contact_k
from slr_warp.kernels import privileged as priv_k


def test_privileged_kernel_matches_numpy():
    # heights on a 0.5 m grid from origin (0, 0): h(x, y) = 0.1 x + 0.2 y is reproduced exactly by
    # bilinear interpolation.
    xs = np.arange(5) * 0.5
    ys = np.arange(4) * 0.5
    grid = (0.1 * xs[None, :] + 0.2 * ys[:, None]).astype(np.float32)
    feet = np.array([[[0.3, 0.4, 0.5], [1.0, 1.2, 0.4], [1.9, 0.1, 0.3], [0.7, 0.7, 1.0]]], np.float32)
    contact = wp.array(np.array([[1, 0, 1, 0]], np.int32), dtype=wp.int32)
    ground = 0.1 * feet[0, :, 0] + 0.2 * feet[0, :, 1]
    expected_h = feet[0, :, 2] - 0.02 - ground

    def run(done, only_done, friction=-1.0):
        foot_height = wp.zeros((1, 4), dtype=float)
        out = wp.full((1, 10), -5.0, dtype=float)
        wp.launch(
            priv_k.privileged_kernel, dim=1,
            inputs=[wp.array(grid), 0.0, 0.0, 2.0, wp.array(feet, dtype=wp.vec3), 0.02, contact,
                    wp.array([friction], dtype=float), 0.8, wp.array([0.25], dtype=float),
                    wp.array([done], dtype=wp.int32), only_done],
            outputs=[foot_height, out],
        )
        return foot_height.numpy()[0], out.numpy()[0]

    heights, e = run(done=0, only_done=0)
    np.testing.assert_allclose(heights, expected_h, atol=1e-6)
    np.testing.assert_allclose(e, [0.8, 0.25, *expected_h, 1, 0, 1, 0], atol=1e-6)
    # a randomised friction (>= 0) is reported as drawn, not the nominal
    _, e = run(done=0, only_done=0, friction=1.7)
    assert e[0] == np.float32(1.7)
    _, e = run(done=0, only_done=0, friction=0.0)
    assert e[0] == 0.0
    # refresh after a reset: untouched unless reset; the contacts are read, not written
    _, e = run(done=0, only_done=1)
    assert np.all(e == -5.0)
    _, e = run(done=1, only_done=1)
    np.testing.assert_allclose(e, [0.8, 0.25, *expected_h, 1, 0, 1, 0], atol=1e-6)
    np.testing.assert_array_equal(contact.numpy(), [[1, 0, 1, 0]])


def test_forgetting_contacts_clears_only_the_reset_worlds():
    trunk = wp.array(np.array([1, 1, 0], np.int32), dtype=wp.int32)
    feet = wp.array(np.array([[1, 0, 1, 1], [1, 1, 1, 1], [0, 1, 0, 0]], np.int32), dtype=wp.int32)
    wp.launch(contact_k.forget_contacts_kernel, dim=3, inputs=[wp.array(np.array([0, 1, 1], np.int32), dtype=wp.int32)],
              outputs=[trunk, feet])
    np.testing.assert_array_equal(trunk.numpy(), [1, 0, 0])
    np.testing.assert_array_equal(feet.numpy(), [[1, 0, 1, 1], [0, 0, 0, 0], [0, 0, 0, 0]])


def test_standing_robot_has_four_feet_on_the_ground():
    cfg = dataclasses.replace(go2_eval_env(go2_env(num_envs=2)), use_cuda_graph=False)
    env = Go2Env(cfg, "cpu")
    env.reset()
    for _ in range(60):
        env.step(torch.zeros(2, 12))
    e = env.privileged_t
    assert torch.all(e[:, 6:] == 1), "all four feet touch the ground"
    assert torch.all(e[:, 2:6].abs() < 0.01), "feet rest on the ground"
    assert torch.allclose(e[:, 0], torch.full((2,), 0.8))  # nominal foot friction
    # lifted 0.5 m: no contact, feet about 0.5 m up
    q = env.state_0.joint_q.numpy().reshape(2, -1)
    q[:, 2] += 0.5
    wp.copy(env.state_0.joint_q, wp.array(q.ravel(), dtype=float))
    env.step(torch.zeros(2, 12))
    assert torch.all(e[:, 6:] == 0)
    assert torch.all(e[:, 2:6] > 0.4)


def test_privileged_of_a_reset_world_describes_its_new_episode():
    cfg = dataclasses.replace(go2_eval_env(go2_env(num_envs=2)), use_cuda_graph=False)
    env = Go2Env(cfg, "cpu")
    env.reset()
    for _ in range(60):
        env.step(torch.zeros(2, 12))
    assert torch.all(env.privileged_t[:, 6:] == 1)
    env.reset(torch.tensor([True, False]))
    e = env.privileged_t
    # world 0 respawned at 0.42 m: feet about 0.1 m up, no contact; world 1 untouched
    assert torch.all(e[0, 6:] == 0) and torch.all(e[0, 2:6] > 0.05)
    assert torch.all(e[1, 6:] == 1)
    fk_feet = env.kinematics.foot_pos_w.numpy()[0, :, 2]
    assert np.all(fk_feet > 0.07)

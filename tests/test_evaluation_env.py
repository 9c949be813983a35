"""Evaluation helpers against a real Go2Env (2 worlds, plane): scripted commands reach the
observation at once, and the sim-to-sim observation and PD loop match the env's."""

import numpy as np
import pytest
import torch
import warp as wp

from slr_warp.envs.config import go2_env
from slr_warp.envs.go2_env import Go2Env
from slr_warp.evaluation.rollout import evaluation_config, scripted_commands_config, set_commands, yaw_of_quat
from slr_warp.robots import go2

mujoco = pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def env():
    cfg = scripted_commands_config(evaluation_config(go2_env(num_envs=2), 2, seed=1, duration_s=5.0))
    return Go2Env(cfg, device="cpu")


def test_scripted_config_keeps_commands(env):
    env.reset()
    command = torch.tensor([[0.7, -0.3, 0.5], [-1.5, 0.1, -2.0]])
    set_commands(env, command)
    np.testing.assert_allclose(env.obs_t[:, 6:9], command * torch.tensor([2.0, 2.0, 0.25]), atol=1e-6)
    for row in range(env.history_length):  # right after a reset every row holds the first observation
        np.testing.assert_allclose(env.history_t[:, row], env.obs_t)
    env.step(torch.zeros(2, 12))
    older = env.history_t[:, :-1, 6:9].clone()
    set_commands(env, 0.5 * command)  # mid-episode: only the newest row changes
    np.testing.assert_allclose(env.history_t[:, :-1, 6:9], older)
    np.testing.assert_allclose(env.history_t[:, -1], env.obs_t)
    set_commands(env, command)
    for _ in range(5):
        env.step(torch.zeros(2, 12))
    # heading mode off and no timed resampling: the env kept the commands
    np.testing.assert_allclose(env.commands_t, command, atol=1e-6)
    np.testing.assert_allclose(env.obs_t[:, 6:9], command * torch.tensor([2.0, 2.0, 0.25]), atol=1e-6)
    mask = torch.tensor([False, True])
    set_commands(env, torch.zeros(2, 3), mask)
    np.testing.assert_allclose(env.commands_t[0], command[0], atol=1e-6)
    assert env.commands_t[1].abs().max() == 0.0 and env.obs_t[1, 6:9].abs().max() == 0.0


def test_yaw_of_quat():
    yaw = torch.tensor([0.3, -2.0, 3.0])
    quat = torch.stack((torch.zeros(3), torch.zeros(3), torch.sin(yaw / 2), torch.cos(yaw / 2)), -1)
    np.testing.assert_allclose(yaw_of_quat(quat), yaw, atol=1e-6)


def _mujoco_state(env, world: int) -> tuple[np.ndarray, np.ndarray]:
    """Newton free-joint state (quat x, y, z, w; world-frame velocities) in MuJoCo's convention."""
    lay = env.layout
    q = env.state_0.joint_q.numpy()[world * lay.coord_stride:(world + 1) * lay.coord_stride].astype(np.float64)
    qd = env.state_0.joint_qd.numpy()[world * lay.dof_stride:(world + 1) * lay.dof_stride].astype(np.float64)
    from slr_warp.evaluation.sim2sim import _rotation

    quat_wxyz = np.array([q[6], q[3], q[4], q[5]])
    rotation = _rotation(quat_wxyz)
    qpos = np.concatenate([q[:3], quat_wxyz, q[7:]])
    qvel = np.concatenate([qd[:3], rotation.T @ qd[3:6], qd[6:]])
    return qpos, qvel


def test_sim2sim_observation_matches_the_env(env):
    from slr_warp.envs.observations import observation_scales
    from slr_warp.evaluation.sim2sim import observation

    env.reset()
    command = torch.tensor([[0.5, 0.2, -0.4], [0.0, -0.6, 1.0]])
    set_commands(env, command)
    generator = torch.Generator().manual_seed(0)
    for _ in range(6):
        actions = 0.5 * torch.randn(2, 12, generator=generator)
        env.step(actions)
    scales, _ = observation_scales(env.cfg)
    for world in range(2):
        qpos, qvel = _mujoco_state(env, world)
        obs = observation(qpos, qvel, command[world].numpy(), actions[world].numpy(),
                          np.asarray(go2.DEFAULT_JOINT_POS), scales, env.cfg.observations.clip)
        np.testing.assert_allclose(obs, env.obs_t[world].numpy(), atol=2e-5)


def test_mujoco_pd_standing_matches_newton(env):
    """Zero actions for 1 s from the spawn pose: MuJoCo and Newton end at the same base height."""
    from slr_warp.evaluation.sim2sim import build_mujoco_model

    env.reset()
    for _ in range(50):
        env.step(torch.zeros(2, 12))
    newton_height = float(wp.to_torch(env.base_pos)[0, 2])
    model = build_mujoco_model()
    data = mujoco.MjData(model)
    data.qpos[:3] = (0.0, 0.0, go2.SPAWN_HEIGHT)
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    data.qpos[7:19] = go2.DEFAULT_JOINT_POS
    default, effort = np.asarray(go2.DEFAULT_JOINT_POS), np.asarray(go2.EFFORT_LIMIT)
    for _ in range(200):
        torque = go2.KP * (default - data.qpos[7:19]) - go2.KD * data.qvel[6:18]
        data.qfrc_applied[6:18] = np.clip(torque, -effort, effort)
        mujoco.mj_step(model, data)
    assert data.qpos[2] == pytest.approx(newton_height, abs=0.01)


def test_sim2sim_targets_match_the_env_with_the_released_control():
    import dataclasses

    import warp as wp

    from slr_warp.envs.config import CONTROLS, go2_env, go2_eval_env
    from slr_warp.envs.go2_env import Go2Env
    from slr_warp.envs.pd_control import joint_action_scales
    from slr_warp.evaluation.sim2sim import targets_and_action

    cfg = dataclasses.replace(go2_eval_env(go2_env(num_envs=1, seed=2)), use_cuda_graph=False,
                              **CONTROLS["released"])
    env = Go2Env(cfg, device="cpu")
    env.reset()
    a1, a2 = 0.4 * torch.randn(2, 1, 12, generator=torch.Generator().manual_seed(3))
    env.step(a1)
    env.step(a2)
    default, scale = np.asarray(go2.DEFAULT_JOINT_POS), joint_action_scales(cfg).astype(np.float64)
    target, action = targets_and_action(a2[0].numpy(), True, a1[0].numpy(), default, scale, 0.2, 100.0)
    np.testing.assert_allclose(target, wp.to_torch(env.pd_control.joint_targets)[0].numpy(), atol=1e-6)
    np.testing.assert_array_equal(action, a2[0].numpy())
    same, inverted = targets_and_action(target, False, a1[0].numpy(), default, scale, 0.2, 100.0)
    np.testing.assert_array_equal(same, target)
    np.testing.assert_allclose(inverted, a2[0].numpy(), atol=1e-6)



def test_a_robot_dropped_on_a_box_tread_rests_at_the_tread_height():
    """Zero action (default pose under PD) for 1 s, landing included: on the 40 cm box platform of
    a box staircase down the robot moves as on a ground plane 40 cm lower (box-sphere and
    plane-sphere contacts are both exact), every foot touching, with the same height above the
    ground in the height lookups."""
    from slr_warp.evaluation.terrain_suite import TrackSpec, build_test_terrain
    from slr_warp.evaluation.track_ground import TrackGround

    suite = build_test_terrain([TrackSpec("box_stairs_down", height=0.2, step_count=2)])
    platform = suite.boxes[0]
    assert platform[2] + platform[5] == pytest.approx(0.4)  # the top of the box the spawn is on
    cfg = evaluation_config(go2_env(num_envs=1), 1, seed=1, duration_s=5.0)
    on_box, on_plane = Go2Env(cfg, device="cpu", terrain=TrackGround(suite)), Go2Env(cfg, device="cpu")
    for env in (on_box, on_plane):
        env.reset()
        for _ in range(50):
            _, _, done, _ = env.step(torch.zeros(1, 12))
            assert not done.any()
    z_box, z_plane = (wp.to_torch(env.base_pos)[0, 2].item() for env in (on_box, on_plane))
    assert z_plane > 0.2  # standing, not lying
    assert z_box - 0.4 == pytest.approx(z_plane, abs=1e-5)
    assert on_box.contacts.foot_contact.numpy().tolist() == [[1, 1, 1, 1]]
    assert on_box.kinematics.base_height.numpy()[0] == pytest.approx(z_plane, abs=1e-5)

"""Go2Env on Warp's CPU device: shapes, zero-copy views, standing, resets, divergence, graphs."""

import dataclasses
import math
import types

import numpy as np
import pytest
import torch
import warp as wp

from slr_warp.envs import env_state
from slr_warp.envs.config import go2_env, go2_eval_env
from slr_warp.envs.device import DeviceError, resolve_device
from slr_warp.envs.go2_env import Go2Env
from slr_warp.kernels.resets import END_REASONS
from slr_warp.robots import go2

N = 4


def make_env(num_envs=N, graph=True, **changes):
    cfg = go2_eval_env(go2_env(num_envs=num_envs, seed=3))
    cfg = dataclasses.replace(cfg, use_cuda_graph=graph, **changes)
    return Go2Env(cfg, device="cpu")


@pytest.fixture(scope="module")
def env():
    return make_env()


def test_shapes_dtypes_and_devices(env):
    obs, hist = env.reset()
    assert obs.shape == (N, 45) and obs.dtype == torch.float32
    assert hist.shape == (N, 10, 45) and hist.dtype == torch.float32
    o, r, d, info = env.step(torch.zeros(N, 12))
    assert o.shape == (N, 45) and r.shape == (N,) and d.shape == (N,)
    assert info["time_out"].shape == (N,) and info["history"].shape == (N, 10, 45)
    for t in (o, r, d, info["time_out"], info["history"]):
        assert t.device.type == "cpu"
    assert torch.isfinite(o).all() and torch.isfinite(r).all()
    with pytest.raises(ValueError, match="shape"):
        env.step(torch.zeros(N, 11))


def test_torch_views_share_memory_with_warp(env):
    pairs = [(env.obs_t, env.observations.obs), (env.history_t, env.observations.history),
             (env.actions_t, env.pd_control.actions), (env.reward_t, env.reward_computer.reward),
             (env.done_t, env.episodes.done)]
    for tensor, array in pairs:
        assert tensor.data_ptr() == array.ptr
    env.step(torch.zeros(N, 12))
    np.testing.assert_array_equal(env.obs_t.numpy(), env.observations.obs.numpy())
    # writing through torch is seen by Warp
    env.actions_t.fill_(0.5)
    assert np.all(env.pd_control.actions.numpy() == 0.5)


# the names a checkpoint stores the env state under (no terrain, no height scan): renaming one
# would stop older runs from resuming
SAVED_STATE = """joint_q joint_qd qacc_warmstart body_q body_qd step_counter actions actions_prev actions_prev2
    kp kd motor_strength joint_targets_prev joint_vel base_pos base_quat base_lin_vel_b base_ang_vel_b
    projected_gravity base_height end_base_pos joint_pos foot_pos_w foot_pos_b foot_vel_b foot_contact
    foot_height privileged episode_step diverged_count spawn_origin commands heading_target command_ranges
    command_curriculum_tally obs history episode_sums delay external_force external_force_left friction
    restitution payload com_offset body_mass body_inv_mass body_com body_inertia body_inv_inertia
    shape_material_mu geom_solref""".split()


def test_the_saved_state_keeps_the_names_older_checkpoints_hold(env):
    assert sorted(env.state_dict()) == sorted(SAVED_STATE)


def test_a_state_saved_before_a_reward_term_was_added_loads_with_zero_sums_for_it(env):
    env.step(torch.zeros(N, 12))
    state = env.state_dict()
    older = dict(state, episode_sums=state["episode_sums"][:, :12])  # the table had 12 terms
    env.reward_computer.episode_sums.fill_(5.0)
    env.load_state_dict(older)
    sums = env.reward_computer.episode_sums.numpy()
    np.testing.assert_array_equal(sums[:, :12], older["episode_sums"].numpy())
    assert sums.shape[1] > 12 and np.all(sums[:, 12:] == 0.0)


def test_a_reward_term_with_state_keeps_it_per_episode_and_saves_it_while_on():
    from slr_warp.envs.config import RewardConfig

    env = make_env(num_envs=2, graph=False, rewards=RewardConfig(feet_air_time=1.0))
    assert set(env.state_dict()) - set(SAVED_STATE) == {"air_time", "last_foot_contact"}
    for _ in range(3):  # spawned in the air: the feet fly
        env.step(torch.zeros(2, 12))
    air = env.reward_computer.term_state["air_time"]
    before = air.numpy().copy()
    assert np.all(before[1] > 0.0)
    env.reset(torch.tensor([True, False]))
    np.testing.assert_array_equal(air.numpy()[0], 0.0)
    np.testing.assert_array_equal(air.numpy()[1], before[1])


def test_the_networks_are_sized_by_the_env_built_or_only_configured(env):
    from slr_warp.algorithms.shapes import EnvShapes
    from slr_warp.runners.config import env_shapes

    assert EnvShapes.of(env) == env_shapes(env.cfg) == EnvShapes(45, 12, 10, privileged_dim=10, height_scan_dim=0)


def test_two_parts_of_the_env_may_not_save_arrays_under_one_name(env):
    class Twin:
        def carried_arrays(self):
            return {"kp": env.pd_control.kd}

    twin = types.SimpleNamespace(state_0=env.state_0, solver=env.solver,
                                 features=(*env.features, Twin()))
    with pytest.raises(ValueError, match="'kp'"):
        env_state.carried_arrays(twin)


def test_history_holds_the_last_observations_in_order(env):
    env.reset()
    seen = []
    for _ in range(12):
        obs, _, done, info = env.step(torch.zeros(N, 12))
        assert not done.any()
        seen.append(obs.clone())
    hist = info["history"]
    for row in range(10):
        torch.testing.assert_close(hist[:, row], seen[2 + row])


def test_reset_fills_history_with_current_observation(env):
    obs, hist = env.reset()
    for row in range(10):
        torch.testing.assert_close(hist[:, row], obs)
    # the previous-action part of o_t is zero right after a reset
    assert torch.all(obs[:, 33:] == 0)


def test_zero_action_standing_for_two_seconds():
    env = make_env(num_envs=2)
    env.reset()
    heights = []
    steps = int(2.0 / env.cfg.policy_dt)
    for _ in range(steps):
        _, _, done, _ = env.step(torch.zeros(2, 12))
        assert not done.any(), "a standing robot must not terminate"
        heights.append(env.base_pos.numpy()[:, 2].copy())
    heights = np.array(heights)
    # Kp 20 alone lets the Go2 sag below its nominal 0.32 m, but it stays up and settles
    assert heights[-1].min() > 0.2
    assert np.abs(heights[-1] - heights[-10]).max() < 0.01
    grav = env.projected_gravity.numpy()
    assert np.all(-grav[:, 2] > math.cos(0.3))
    assert env.diverged_worlds() == 0


def test_masked_reset_touches_only_masked_worlds(env):
    env.reset()
    for _ in range(5):
        env.step(torch.full((N, 12), 0.3))
    q_before = env.state_0.joint_q.numpy().reshape(N, -1).copy()
    obs_before = env.obs_t.clone()
    hist_before = env.history_t.clone()
    cmd_before = env.commands_t.clone()
    mask = torch.tensor([False, True, False, True])
    env.reset(mask)
    q_after = env.state_0.joint_q.numpy().reshape(N, -1)
    keep = ~mask
    np.testing.assert_array_equal(q_after[keep.numpy()], q_before[keep.numpy()])
    torch.testing.assert_close(env.obs_t[keep], obs_before[keep])
    torch.testing.assert_close(env.history_t[keep], hist_before[keep])
    torch.testing.assert_close(env.commands_t[keep], cmd_before[keep])
    # the reset worlds are back at the default pose (evaluation config: no pose randomisation)
    np.testing.assert_allclose(q_after[mask.numpy(), 7:], np.tile(go2.DEFAULT_JOINT_POS, (2, 1)), atol=1e-6)
    assert torch.all(env.episode_step_t[mask] == 0)
    assert torch.all(env.obs_t[mask, 33:] == 0)


def test_time_out_flags_and_auto_reset():
    env = make_env(num_envs=2, episode_length_s=0.2)  # 10 policy steps
    env.reset()
    for i in range(10):
        _, _, done, info = env.step(torch.zeros(2, 12))
        if i < 9:
            assert not done.any()
    assert done.all() and info["time_out"].all() and not info["terminated"].any()
    assert torch.all(env.episode_step_t == 0)
    ends = env.episode_end_reasons()
    assert ends["time_out"].all() and not any(ends[k].any() for k in ("trunk_contact", "tilt", "diverged"))


def test_trunk_contact_terminates():
    env = make_env(num_envs=2, termination=dataclasses.replace(go2_env().termination, base_contact=True,
                                                               max_tilt_rad=math.pi))
    env.reset()
    # put world 0 upside down just above the ground: its trunk lands on the terrain
    q = env.state_0.joint_q.numpy().reshape(2, -1)
    q[0, 2] = 0.12
    q[0, 3:7] = [1.0, 0.0, 0.0, 0.0]  # 180 deg about x
    wp.copy(env.state_0.joint_q, wp.array(q.ravel(), dtype=float))
    terminated = False
    for _ in range(25):
        _, _, done, info = env.step(torch.zeros(2, 12))
        if info["terminated"][0]:
            terminated = True
            break
        assert not done[1]
    assert terminated
    ends = env.episode_end_reasons()
    assert ends["trunk_contact"][0] and not (ends["tilt"][0] or ends["time_out"][0] or ends["diverged"][0])
    assert not any(ends[k][1] for k in ends)


def test_upside_down_world_without_trunk_termination_ends_by_tilt():
    env = make_env(num_envs=2, termination=dataclasses.replace(go2_env().termination, base_contact=False))
    env.reset()
    q = env.state_0.joint_q.numpy().reshape(2, -1)
    q[0, 2] = 0.12
    q[0, 3:7] = [1.0, 0.0, 0.0, 0.0]  # 180 deg about x: tilt pi > max_tilt_rad
    wp.copy(env.state_0.joint_q, wp.array(q.ravel(), dtype=float))
    _, _, done, info = env.step(torch.zeros(2, 12))
    ends = env.episode_end_reasons()
    assert tuple(ends) == END_REASONS
    assert done[0] and info["terminated"][0] and not done[1]
    assert ends["tilt"][0] and not (ends["trunk_contact"][0] or ends["time_out"][0] or ends["diverged"][0])


def test_diverged_world_is_reset_and_counted():
    env = make_env(num_envs=3)
    env.reset()
    q = env.state_0.joint_q.numpy().reshape(3, -1)
    q[1, 9] = np.nan
    wp.copy(env.state_0.joint_q, wp.array(q.ravel(), dtype=float))
    _, reward, done, info = env.step(torch.zeros(3, 12))
    assert done[1] and info["terminated"][1]
    assert env.diverged_worlds() == 1
    ends = env.episode_end_reasons()
    assert ends["diverged"][1] and not (ends["tilt"][1] or ends["trunk_contact"][1] or ends["time_out"][1])
    assert torch.isfinite(reward).all() and reward[1] == 0
    assert torch.isfinite(env.reward_terms_t).all() and torch.isfinite(env.episode_reward_means_t).all()
    for _ in range(5):
        obs, _, done, _ = env.step(torch.zeros(3, 12))
        assert torch.isfinite(obs).all()
    assert np.isfinite(env.state_0.joint_q.numpy()).all()
    assert env.diverged_worlds() == 1


def test_graph_replay_equals_eager_stepping():
    results = []
    for graph in (True, False):
        cfg = dataclasses.replace(go2_env(num_envs=2, seed=11), use_cuda_graph=graph)
        env = Go2Env(cfg, device="cpu")
        actions = torch.linspace(-1, 1, 24).reshape(2, 12)
        out = []
        for _ in range(6):
            obs, rew, _, _ = env.step(actions)
            out.append((obs.clone(), rew.clone()))
        results.append(out)
    for (o1, r1), (o2, r2) in zip(*results):
        torch.testing.assert_close(o1, o2, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(r1, r2, atol=1e-6, rtol=1e-5)


def test_cuda_without_gpu_is_a_clear_error():
    if wp.is_cuda_available() and torch.cuda.is_available():
        pytest.skip("a GPU is present")
    with pytest.raises(DeviceError, match="--device cpu"):
        resolve_device("cuda")
    with pytest.raises(DeviceError, match="unknown device"):
        resolve_device("tpu")
    import subprocess
    import sys

    script = ("from slr_warp.envs.device import DeviceError, resolve_device\n"
              "try:\n    resolve_device('cuda')\nexcept DeviceError as exc:\n    print(exc)")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert "torch sees no CUDA device" in done.stdout, done.stdout + done.stderr
    assert "initialized" not in done.stdout + done.stderr  # Warp is not started (its banner) to say so


def test_set_commands_reaches_the_observation_at_once_and_stays():
    cfg = go2_eval_env(go2_env(num_envs=3, seed=4))
    cfg = dataclasses.replace(cfg, commands=dataclasses.replace(cfg.commands, heading_mode=False, resample_time_s=0.0))
    env = Go2Env(cfg, device="cpu")
    env.reset()
    before = env.commands_t.clone()
    cmd = torch.tensor([[0.5, -0.2, 0.3], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    env.set_commands(cmd, mask=torch.tensor([True, False, True]))
    expected = torch.stack([cmd[0], before[1], cmd[2]])
    torch.testing.assert_close(env.commands_t, expected)
    scale = torch.tensor([2.0, 2.0, 0.25])
    torch.testing.assert_close(env.obs_t[:, 6:9], expected * scale)
    torch.testing.assert_close(env.history_t[:, -1, 6:9], expected * scale)
    for _ in range(3):
        obs, *_ = env.step(torch.zeros(3, 12))
    torch.testing.assert_close(env.commands_t, expected)  # never resampled
    env.reset(torch.tensor([True, True, True]))
    torch.testing.assert_close(env.commands_t, expected)  # not even at a reset
    torch.testing.assert_close(env.obs_t[:, 6:9], expected * scale)


def test_end_base_pos_keeps_the_position_before_a_reset():
    env = make_env(num_envs=2, episode_length_s=0.1)  # 5 policy steps
    env.reset()
    for _ in range(4):
        env.step(torch.zeros(2, 12))
    last = env.base_pos_t.clone()
    _, _, done, _ = env.step(torch.zeros(2, 12))
    assert done.all()
    # the respawned base is at the spawn height; the end-of-episode one had sagged to standing
    assert torch.all(env.base_pos_t[:, 2] > env.end_base_pos_t[:, 2] + 0.05)
    assert torch.all((env.end_base_pos_t - last).norm(dim=1) < 0.05)


def test_solver_usage_reports_buffer_fill(env):
    env.reset()
    for _ in range(30):
        env.step(torch.zeros(N, 12))
    usage = env.solver_usage()
    # four feet on the ground in every world: 4 N contacts of naconmax, 4 x 4 pyramidal rows per world
    d = env.solver.mjw_data
    assert usage["contacts"] == pytest.approx(float(d.nacon.numpy()[0]) / d.naconmax)
    assert 4 * N / d.naconmax <= usage["contacts"] < 1.0
    assert 0.0 < usage["constraints"] < 1.0


def test_released_control_filters_and_scales_the_joint_targets():
    from slr_warp.envs.config import CONTROLS

    env = make_env(**CONTROLS["released"])
    env.reset()
    a1 = torch.linspace(-2, 2, N * 12).reshape(N, 12)
    a2 = torch.linspace(1, -1, N * 12).reshape(N, 12)
    default = torch.tensor(np.array(go2.DEFAULT_JOINT_POS), dtype=torch.float32)
    scale = torch.tensor([0.125, 0.25, 0.25] * 4)  # 0.25 rad per unit, hips at half
    _, _, done, _ = env.step(a1)
    assert not done.any()
    torch.testing.assert_close(env.obs_t[:, 33:], a1)  # the last-action block the export reads
    reset = torch.tensor([True, False, True, False])
    env.reset(reset)
    env.step(a2)
    prev = torch.where(reset[:, None], torch.zeros_like(a1), a1)  # a_(t-1) = 0 after a reset
    torch.testing.assert_close(wp.to_torch(env.pd_control.joint_targets), default + scale * (0.8 * a2 + 0.2 * prev))
    assert env.pd_control.kp.numpy().min() == env.pd_control.kp.numpy().max() == 40.0  # evaluation copy: no randomisation


@pytest.mark.parametrize("graph", [True, False])
def test_the_noise_counter_advances_once_per_step_and_per_reset(graph):
    # every draw (noise, commands, pushes) is keyed by this counter: a step that did not advance it
    # would repeat the last step's noise
    env = make_env(graph=graph)
    start = int(env.step_counter.numpy()[0])
    env.reset()
    assert int(env.step_counter.numpy()[0]) == start + 1
    for k in range(1, 4):
        env.step(torch.zeros(N, 12))
        assert int(env.step_counter.numpy()[0]) == start + 1 + k


def test_spread_episode_steps_shortens_each_first_episode_by_its_draw():
    env = make_env(num_envs=8, episode_length_s=0.4)  # 20 policy steps
    env.reset()
    env.spread_episode_steps()
    start = env.episode_step_t.clone()
    assert start.min() >= 0 and start.max() < 20 and len(set(start.tolist())) > 1
    first_end = torch.full((8,), -1)
    for i in range(20):
        _, _, done, info = env.step(torch.zeros(8, 12))
        assert not info["terminated"].any()  # standing still: only time-outs end episodes here
        first_end[(first_end < 0) & done.bool()] = i + 1
    torch.testing.assert_close(first_end, 20 - start.long())


def test_released_termination_ends_episodes_by_time_out_only():
    from slr_warp.envs.config import TERMINATIONS

    env = make_env(num_envs=2, termination=TERMINATIONS["released"]())
    env.reset()
    q = env.state_0.joint_q.numpy().reshape(2, -1)
    q[0, 2] = 0.12
    q[0, 3:7] = [1.0, 0.0, 0.0, 0.0]  # upside down on its trunk: tilt pi and a trunk contact
    wp.copy(env.state_0.joint_q, wp.array(q.ravel(), dtype=float))
    for _ in range(25):
        _, _, done, info = env.step(torch.zeros(2, 12))
        assert not done.any() and not info["terminated"].any()
    assert TERMINATIONS["paper"]() == go2_env().termination


def test_released_spawn_starts_robots_in_any_orientation_and_needs_the_released_termination():
    from slr_warp.cli.train import ConfigError, build_parser, config_from_args
    from slr_warp.envs.config import SPAWNS, TERMINATIONS, validate

    assert SPAWNS["paper"]() == go2_env().init_state and not go2_env().init_state.random_orientation
    spawn = dataclasses.replace(SPAWNS["released"](), joint_pos_factor=(1.0, 1.0))
    env = make_env(num_envs=16, termination=TERMINATIONS["released"](), init_state=spawn)
    env.reset()
    up = -env.projected_gravity.numpy()[:, 2]  # body z . world z
    assert up.min() < 0.0 < up.max() and (up < 0.9).sum() >= 8  # most robots start far from upright
    h = env.base_pos.numpy()[:, 2] - env.episodes.spawn_origin.numpy()[:, 2]
    assert np.all(h >= 0.42 - 1e-5) and np.all(h <= 0.62 + 1e-5) and np.ptp(h) > 0.05
    # evaluation always starts upright at the nominal height
    ev = go2_eval_env(dataclasses.replace(go2_env(), init_state=SPAWNS["released"](),
                                          termination=TERMINATIONS["released"]()))
    assert not ev.init_state.random_orientation and ev.init_state.spawn_height_jitter == 0.0
    with pytest.raises(ValueError, match="--termination released"):
        validate(dataclasses.replace(go2_env(), init_state=SPAWNS["released"]()))
    parse = build_parser().parse_args
    with pytest.raises(ConfigError, match="77% of the robots"):
        config_from_args(parse(["--spawn", "released", "--num-envs", "4"]))
    cfg = config_from_args(parse(["--spawn", "released", "--termination", "released", "--num-envs", "4"]))
    assert cfg.env.init_state == SPAWNS["released"]()

"""Batched Go2 locomotion environment on Newton (MuJoCo-Warp), all per-step work in Warp kernels.

``env.step(actions)`` takes and returns torch tensors on the env's device that share memory with
Warp arrays. One step = actions -> joint targets, ``decimation`` physics substeps each with a PD
torque kernel, then base state, terminations, rewards, resets, commands and observations. With
``use_cuda_graph`` the whole step is captured once and replayed (on CPU as well as CUDA).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import warp as wp

import newton
from mujoco_warp import OverflowType
from slr_warp.envs import env_state
from slr_warp.envs.contact_depth import ContactDepthLimit
from slr_warp.envs.command_curriculum import CommandCurriculum
from slr_warp.envs.config import EnvConfig, validate
from slr_warp.envs.device import resolve_device, share_stream_with_torch
from slr_warp.envs.foot_contact import FootSurfaceContact
from slr_warp.envs.randomization import DomainRandomizer
from slr_warp.envs.rewards import RewardComputer
from slr_warp.envs.scene import build_scene, geom_classes, geom_foot_ids
from slr_warp.envs.terrain import HeightGrid, HeightScan
from slr_warp.kernels import commands as cmd_k
from slr_warp.kernels import contacts as contact_k
from slr_warp.kernels import kinematics as kin_k
from slr_warp.kernels import observations as obs_k
from slr_warp.kernels import pd_control as pd_k
from slr_warp.kernels import privileged as priv_k
from slr_warp.kernels import resets as reset_k
from slr_warp.kernels.resets import END_REASONS
from slr_warp.robots import go2

OBS_DIM = obs_k.OBS_DIM
ACTION_DIM = go2.NUM_JOINTS


def observation_scales(cfg: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension scale and noise amplitude (45 each) of o_t for ``cfg.observations``."""
    o = cfg.observations
    scales = np.concatenate([
        np.full(3, o.ang_vel_scale),
        np.ones(3),
        [o.lin_vel_cmd_scale, o.lin_vel_cmd_scale, o.yaw_cmd_scale],
        np.full(12, o.joint_pos_scale),
        np.full(12, o.joint_vel_scale),
        np.ones(12),
    ]).astype(np.float32)
    noise = np.concatenate([
        np.full(3, o.noise_ang_vel),
        np.full(3, o.noise_gravity),
        np.zeros(3),
        np.full(12, o.noise_joint_pos),
        np.full(12, o.noise_joint_vel),
        np.zeros(12),
    ]).astype(np.float32)
    return scales, noise


def joint_action_scales(cfg: EnvConfig) -> np.ndarray:
    """(12,) rad per unit action, tree order: ``action_scale``, times ``hip_action_scale`` on the
    hip (abduction) joints."""
    hip = np.array([name.endswith("_hip_joint") for name in go2.JOINT_NAMES])
    return np.where(hip, cfg.action_scale * cfg.hip_action_scale, cfg.action_scale).astype(np.float32)


class Go2Env:
    """N Go2 worlds in one Newton model; see the module docstring for the step."""

    def __init__(self, cfg: EnvConfig, device: str = "cpu", terrain=None):
        validate(cfg)
        self.cfg = cfg
        self.device = resolve_device(device)
        wp.init()
        share_stream_with_torch(self.device, cfg.cuda_stream)
        self.num_envs = cfg.num_envs
        self.num_obs = OBS_DIM
        self.num_actions = ACTION_DIM
        self.history_length = cfg.observations.history_length
        self.max_episode_steps = cfg.max_episode_steps
        self.terrain = terrain

        with wp.ScopedDevice(self.device):
            self.model, self.layout = build_scene(
                cfg.num_envs, self.device, terrain, cfg.init_state.spawn_height, cfg.non_colliding_geoms
            )
            s = cfg.solver
            self.solver = newton.solvers.SolverMuJoCo(
                self.model,
                njmax=s.njmax,
                nconmax=s.nconmax,
                iterations=s.iterations,
                ls_iterations=s.ls_iterations,
                integrator=s.integrator,
                cone=s.cone,
            )
            # Hitting the solver's iteration limits is normal while robots fall; keep the printed
            # warnings to buffer overflows (which drop contacts; see solver_usage()).
            opt = self.solver.mjw_model.opt
            opt.warn_overflow = int(opt.warn_overflow) & ~int(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS)
            self.foot_surface = None
            if s.foot_contact == "surface" and terrain is not None:
                feet = geom_foot_ids(self.solver, self.layout)
                self.foot_surface = FootSurfaceContact(self.solver, feet, self.device)
            self.depth_limit = None
            if s.contact_depth_limit > 0.0:
                self.depth_limit = ContactDepthLimit(self.solver, s.contact_depth_limit, self.device)
            self.state_0 = self.model.state()
            self.state_1 = self.model.state()
            self.control = self.model.control()
            if terrain is not None:
                terrain.setup(
                    self.num_envs, self.device, episode_length_s=cfg.episode_length_s, seed=cfg.seed,
                    body_stride=self.layout.body_stride, base_body=self.layout.base_body,
                )
            self.randomizer = DomainRandomizer(cfg, self.model, self.solver, self.layout, self.device)
            self._allocate()
            self.geom_class = geom_classes(self.solver, self.layout, self.device)
            self.randomizer.randomize_model()
            self.graph = None
            self._warm_up()
            if cfg.use_cuda_graph:
                self._capture()

    # ------------------------------------------------------------------ buffers
    def _allocate(self) -> None:
        n, d = self.num_envs, self.device
        cfg = self.cfg
        zeros = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=d)  # noqa: E731
        self.default_joint_pos = wp.array(go2.DEFAULT_JOINT_POS, dtype=float, device=d)
        self.joint_action_scale = wp.array(joint_action_scales(cfg), dtype=float, device=d)
        self.effort_limit = wp.array(go2.EFFORT_LIMIT, dtype=float, device=d)
        self.kp = wp.full((n, ACTION_DIM), cfg.kp, dtype=float, device=d)
        self.kd = wp.full((n, ACTION_DIM), cfg.kd, dtype=float, device=d)
        self.motor_strength = wp.full((n, ACTION_DIM), 1.0, dtype=float, device=d)
        scales, noise = observation_scales(cfg)
        self.obs_scales = wp.array(scales, dtype=float, device=d)
        self.obs_noise = wp.array(noise, dtype=float, device=d)

        self.actions = zeros((n, ACTION_DIM))
        self.actions_prev = zeros((n, ACTION_DIM))
        self.actions_prev2 = zeros((n, ACTION_DIM))
        self.joint_targets = zeros((n, ACTION_DIM))
        self.joint_targets_prev = zeros((n, ACTION_DIM))
        self.joint_torques = zeros((n, ACTION_DIM))

        self.base_pos = zeros(n, wp.vec3)
        self.end_base_pos = zeros(n, wp.vec3)  # base position at the end of the step, before resets
        self.base_quat = zeros(n, wp.quat)
        self.base_lin_vel_b = zeros(n, wp.vec3)
        self.base_ang_vel_b = zeros(n, wp.vec3)
        self.projected_gravity = zeros(n, wp.vec3)
        self.commands = zeros(n, wp.vec3)
        self.heading_target = zeros(n)
        if self.terrain is None:
            self.spawn_origin = zeros(n, wp.vec3)
        else:
            self.spawn_origin = self.terrain.env_origins

        self.joint_pos = zeros((n, ACTION_DIM))
        self.joint_vel = zeros((n, ACTION_DIM))
        self.joint_vel_prev = zeros((n, ACTION_DIM))
        self.foot_bodies = wp.array(self.layout.foot_bodies, dtype=int, device=d)
        self.foot_pos_w = zeros((n, 4), wp.vec3)
        self.foot_pos_b = zeros((n, 4), wp.vec3)
        self.foot_vel_b = zeros((n, 4), wp.vec3)
        self.base_height = zeros(n)
        if self.terrain is None:  # flat ground at z = 0: a 2 x 2 grid of zeros (lookups clamp to it)
            self.height_grid = HeightGrid(np.zeros((2, 2), np.float32), (-1.0, -1.0), 2.0, device=d)
        else:
            self.height_grid = self.terrain.grid
        self.foot_contact = zeros((n, 4), wp.int32)
        self.foot_height = zeros((n, 4))
        self.privileged = zeros((n, priv_k.PRIVILEGED_DIM))
        self.height_scan = None
        if cfg.height_scan:
            self.height_scan = HeightScan(
                self.height_grid, n, body_offset=self.layout.base_body, body_stride=self.layout.body_stride
            )

        self.obs = zeros((n, OBS_DIM))
        self.history = zeros((n, self.history_length, OBS_DIM))
        reward_inputs = {name: getattr(self, name) for name in (
            "base_lin_vel_b", "base_ang_vel_b", "projected_gravity", "commands", "base_height", "joint_vel",
            "joint_vel_prev", "actions", "actions_prev", "actions_prev2", "foot_pos_b", "foot_vel_b")}
        reward_inputs["joint_torque"] = self.joint_torques
        self.reward_computer = RewardComputer(cfg.rewards, n, reward_inputs, dt_policy=cfg.policy_dt, device=d)
        self.reward = self.reward_computer.reward
        self.command_curriculum = CommandCurriculum(
            cfg.commands, cfg.max_episode_steps, cfg.episode_length_s, cfg.rewards.tracking_lin_vel, device=d
        )

        self.episode_step = zeros(n, wp.int32)
        self.trunk_contact = zeros(n, wp.int32)
        self.terminated = zeros(n, wp.int32)
        self.time_out = zeros(n, wp.int32)
        self.diverged = zeros(n, wp.int32)
        self.end_reason = zeros(n, wp.int32)
        self.done = zeros(n, wp.int32)
        self.diverged_count = zeros(1, int)
        self.world_mask = zeros(n + 1, wp.bool)
        self.step_counter = zeros(1, int)

        # torch views (shared memory, no copies)
        t = wp.to_torch
        self.obs_t = t(self.obs)
        self.history_t = t(self.history)
        self.actions_t = t(self.actions)
        self.reward_t = t(self.reward)
        self.done_t = t(self.done)
        self.time_out_t = t(self.time_out)
        self.terminated_t = t(self.terminated)
        self.end_reason_t = t(self.end_reason)
        self.episode_step_t = t(self.episode_step)
        self.commands_t = t(self.commands)
        self.commands_2d = wp.from_torch(self.commands_t)
        self.base_pos_t = t(self.base_pos)
        self.end_base_pos_t = t(self.end_base_pos)
        self.base_lin_vel_t = t(self.base_lin_vel_b)
        self.base_ang_vel_t = t(self.base_ang_vel_b)
        self.diverged_count_t = t(self.diverged_count)
        self.privileged_t = t(self.privileged)
        self.foot_contact_t = t(self.foot_contact)
        self.height_scan_t = t(self.height_scan.heights) if self.height_scan is not None else None
        self.reward_terms_t = t(self.reward_computer.term_values)
        self.episode_reward_means_t = t(self.reward_computer.episode_term_means)
        self.episode_reset_count_t = t(self.reward_computer.reset_count)

    # ------------------------------------------------------------------ stepping
    def _physics(self) -> None:
        """Joint targets from the actions, then ``decimation`` PD + solver substeps."""
        n, lay, cfg = self.num_envs, self.layout, self.cfg
        wp.launch(
            pd_k.actions_to_targets_kernel,
            dim=(n, ACTION_DIM),
            inputs=[
                self.actions, self.actions_prev, self.default_joint_pos, self.joint_action_scale,
                cfg.action_clip, cfg.action_filter,
            ],
            outputs=[self.joint_targets],
        )
        for substep in range(cfg.decimation):
            wp.launch(
                pd_k.pd_torque_kernel,
                dim=(n, ACTION_DIM),
                inputs=[
                    self.state_0.joint_q, self.state_0.joint_qd, self.joint_targets, self.joint_targets_prev,
                    self.randomizer.delay, substep, self.randomizer.external_force, self.kp, self.kd,
                    self.motor_strength, self.effort_limit, lay.coord_stride, 7, lay.dof_stride, 6,
                ],
                outputs=[self.control.joint_f, self.joint_torques, self.randomizer.external_force_left],
            )
            self.solver.step(self.state_0, self.state_1, self.control, None, cfg.sim_dt)
            self.state_0, self.state_1 = self.state_1, self.state_0
        wp.copy(self.joint_targets_prev, self.joint_targets)

    def _base_state(self) -> None:
        lay = self.layout
        wp.launch(
            obs_k.base_state_kernel,
            dim=self.num_envs,
            inputs=[self.state_0.joint_q, self.state_0.joint_qd, lay.coord_stride, lay.dof_stride],
            outputs=[self.base_pos, self.base_quat, self.base_lin_vel_b, self.base_ang_vel_b, self.projected_gravity],
        )

    def _contacts(self) -> None:
        """Trunk and foot contacts of the step just simulated, in one pass over the contacts."""
        data = self.solver.mjw_data
        self.trunk_contact.zero_()
        self.foot_contact.zero_()
        wp.launch(
            contact_k.contact_flags_kernel,
            dim=data.naconmax,
            inputs=[data.nacon, data.contact.geom, data.contact.worldid, data.contact.dist, self.geom_class],
            outputs=[self.trunk_contact, self.foot_contact],
        )

    def _terminations(self) -> None:
        lay, t = self.layout, self.cfg.termination
        wp.launch(
            reset_k.termination_kernel,
            dim=self.num_envs,
            inputs=[
                self.state_0.joint_q, self.state_0.joint_qd, lay.coord_stride, lay.dof_stride,
                self.projected_gravity, self.trunk_contact, int(t.base_contact), math.cos(t.max_tilt_rad),
                t.max_joint_speed, t.max_base_speed, self.max_episode_steps,
            ],
            outputs=[self.episode_step, self.terminated, self.time_out, self.diverged, self.done, self.end_reason,
                     self.diverged_count],
        )

    def _kinematics(self) -> None:
        """Joint and foot state and base height above the terrain after the physics substeps."""
        lay = self.layout
        wp.launch(
            kin_k.joint_state_kernel,
            dim=(self.num_envs, ACTION_DIM),
            inputs=[self.state_0.joint_q, self.state_0.joint_qd, lay.coord_stride, lay.dof_stride],
            outputs=[self.joint_pos, self.joint_vel],
        )
        wp.launch(
            kin_k.foot_state_kernel,
            dim=(self.num_envs, 4),
            inputs=[
                self.state_0.body_q, self.state_0.body_qd, self.model.body_com, self.foot_bodies,
                lay.body_stride, lay.base_body, wp.vec3(*go2.FOOT_OFFSET),
            ],
            outputs=[self.foot_pos_w, self.foot_pos_b, self.foot_vel_b],
        )
        wp.launch(
            kin_k.base_height_terrain_kernel,
            dim=self.num_envs,
            inputs=[*self.height_grid.kernel_args(), self.base_pos],
            outputs=[self.base_height],
        )

    def _privileged(self, only_reset: bool = False) -> None:
        """e_t: friction, restitution, foot heights and contacts (and the height scan if enabled).

        With ``only_reset`` just the worlds flagged in ``done`` are refreshed (after their reset).
        """
        wp.launch(
            priv_k.privileged_kernel,
            dim=self.num_envs,
            inputs=[
                *self.height_grid.kernel_args(), self.foot_pos_w, go2.FOOT_RADIUS, self.foot_contact,
                self.randomizer.friction, go2.FOOT_FRICTION, self.randomizer.restitution, self.done, int(only_reset),
            ],
            outputs=[self.foot_contact, self.foot_height, self.privileged],
        )
        if self.height_scan is not None:
            self.height_scan.update(self.state_0.body_q)

    def _rewards(self) -> None:
        """Reward of the step just simulated (before resets), per-term episode sums for logging."""
        self.reward_computer.compute()
        rc = self.reward_computer
        wp.launch(
            reset_k.drop_diverged_rewards_kernel,
            dim=self.num_envs,
            inputs=[self.diverged],
            outputs=[rc.reward, rc.term_values, rc.episode_sums],
        )
        rc.reset_episode_sums(self.done, self.cfg.episode_length_s)
        self.command_curriculum.update(rc.term_totals, rc.reset_count, self.step_counter)

    def _reset_done(self, shift_actions: bool, curriculum: bool) -> None:
        """Re-initialise the worlds flagged in ``done`` and clear their solver buffers.

        With ``shift_actions`` the action history of the other worlds moves on by one step; with
        ``curriculum`` the terrain curriculum moves the finished worlds (not the diverged ones) up or down
        a level first.
        """
        lay, init = self.layout, self.cfg.init_state
        if curriculum and self.terrain is not None:
            wp.launch(reset_k.curriculum_mask_kernel, dim=self.num_envs, inputs=[self.done, self.diverged],
                      outputs=[self.world_mask])
            self.terrain.update_curriculum(self.world_mask[: self.num_envs], self.state_0.body_q, self.commands_2d)
        wp.launch(
            reset_k.shift_actions_kernel,
            dim=(self.num_envs, ACTION_DIM),
            inputs=[self.actions, self.done, int(shift_actions)],
            outputs=[self.actions_prev, self.actions_prev2],
        )
        wp.launch(
            reset_k.reset_state_kernel,
            dim=self.num_envs,
            inputs=[
                self.done, self.spawn_origin, self.default_joint_pos, init.spawn_height, init.spawn_height_jitter,
                init.xy_offset, int(init.randomize_yaw), int(init.random_orientation), wp.vec2(*init.joint_pos_factor), init.base_lin_vel, init.base_ang_vel,
                lay.coord_stride, lay.dof_stride, self.cfg.seed, self.step_counter,
            ],
            outputs=[self.state_0.joint_q, self.state_0.joint_qd, self.episode_step, self.world_mask],
        )
        self.randomizer.randomize_actuation(
            self.done, self.default_joint_pos, self.step_counter, self.kp, self.kd, self.motor_strength,
            self.joint_targets_prev,
        )
        self.solver.reset(self.state_0, world_mask=self.world_mask, flags=0)

    def _refresh_reset_worlds(self) -> None:
        """Forward kinematics of the worlds just reset, then their joint, foot and privileged state.

        The solver updates bodies only when it steps; without this, a reset world's first
        observation of e_t (and joint velocity history) would describe the previous episode.
        """
        newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0,
                       mask=self.world_mask[: self.num_envs])
        self._base_state()
        self._kinematics()
        self._privileged(only_reset=True)
        if self.height_scan is not None:
            self.height_scan.update(self.state_0.body_q)

    def _observe(self, only_reset: bool = False) -> None:
        """Commands, o_t and the history, from the base state that ``_refresh_reset_worlds`` just
        computed for the (possibly reset) current state.

        With ``only_reset`` the worlds not flagged in ``done`` are left exactly as they were.
        """
        lay, c, o = self.layout, self.cfg.commands, self.cfg.observations
        wp.launch(
            cmd_k.command_kernel,
            dim=self.num_envs,
            inputs=[
                self.base_quat, self.episode_step, self._resample_interval(),
                self.command_curriculum.ranges, wp.vec2(*c.ang_vel_yaw), wp.vec2(*c.heading),
                int(c.heading_mode), c.heading_gain, c.yaw_rate_limit, c.min_lin_vel_norm, self.cfg.seed,
                self.step_counter, self.done, int(only_reset),
            ],
            outputs=[self.commands, self.heading_target],
        )
        wp.launch(
            obs_k.observation_kernel,
            dim=(self.num_envs, OBS_DIM),
            inputs=[
                self.base_ang_vel_b, self.projected_gravity, self.commands, self.state_0.joint_q,
                self.state_0.joint_qd, self.default_joint_pos, self.actions_prev, lay.coord_stride,
                lay.dof_stride, self.obs_scales, self.obs_noise, int(o.add_noise), o.clip, self.cfg.seed,
                self.step_counter, self.done, int(only_reset),
            ],
            outputs=[self.obs],
        )
        wp.launch(
            obs_k.history_push_kernel,
            dim=(self.num_envs, OBS_DIM),
            inputs=[self.obs, self.done, int(only_reset)],
            outputs=[self.history],
        )
        wp.launch(obs_k.advance_counter_kernel, dim=1, outputs=[self.step_counter])

    def _resample_interval(self) -> int:
        """Command resampling period in policy steps; 0 (never) when ``resample_time_s <= 0``."""
        t = self.cfg.commands.resample_time_s
        return 0 if t <= 0 else max(1, round(t / self.cfg.policy_dt))

    def set_commands(self, commands: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Set (vx, vy, yaw rate) of the envs in ``mask`` (all when None) now, between steps.

        The observation and the newest history row (every row for an env just reset) see the new
        command at once. With
        ``commands.resample_time_s <= 0`` and heading mode off, commands stay as set (also across
        resets): the way to script evaluations.
        """
        n = self.num_envs
        cmd = torch.as_tensor(commands, dtype=torch.float32, device=self.obs_t.device).reshape(n, 3).contiguous()
        m = torch.ones(n, dtype=torch.int32, device=cmd.device) if mask is None else \
            torch.as_tensor(mask, device=cmd.device).to(torch.int32).reshape(n).contiguous()
        o = self.cfg.observations
        with wp.ScopedDevice(self.device):
            wp.launch(
                cmd_k.set_commands_kernel,
                dim=n,
                inputs=[wp.from_torch(cmd), wp.from_torch(m), self.episode_step, o.lin_vel_cmd_scale, o.yaw_cmd_scale],
                outputs=[self.commands, self.obs, self.history],
            )

    def _step_graph_body(self) -> None:
        wp.copy(self.joint_vel_prev, self.joint_vel)
        self._physics()
        self._base_state()
        self._kinematics()
        wp.copy(self.end_base_pos, self.base_pos)
        self._contacts()
        self._privileged()
        self._terminations()
        self._rewards()
        self._reset_done(shift_actions=True, curriculum=True)
        self.randomizer.perturb(self.episode_step, self.state_0.joint_qd, self.step_counter)
        self._refresh_reset_worlds()
        self._observe()

    def _warm_up(self) -> None:
        """Run one step (compiles every kernel, lets the solver allocate), then start afresh.

        Afterwards every buffer that carries state between steps is as it was before the first
        step, so graph replay and eager stepping produce the same trajectories.
        """
        self.reset()
        self._step_graph_body()
        for array in (
            self.actions, self.actions_prev, self.actions_prev2, self.joint_vel, self.joint_vel_prev,
            self.commands, self.heading_target, self.episode_step, self.step_counter, self.diverged_count,
            self.reward_computer.episode_sums, self.joint_targets_prev, self.randomizer.external_force,
            self.randomizer.external_force_left,
        ):
            array.zero_()
        self.command_curriculum.restart()
        self.solver.reset(self.state_0, flags=0)
        self.reset()

    def _capture(self) -> None:
        """Capture one env step into a graph (replayed by ``step``)."""
        with wp.ScopedCapture(device=self.device) as capture:
            self._step_graph_body()
        self.graph = capture.graph

    def step(self, actions: torch.Tensor):
        """Advance every world by one policy step (``decimation`` physics steps).

        Args:
            actions: (num_envs, 12) float32 tensor on the env's device.

        Returns:
            (obs (N, 45), reward (N,), done (N,) int32, info) where ``info`` holds ``time_out``
            (N,), ``terminated`` (N,) and ``history`` (N, H, 45). All are views of Warp arrays,
            overwritten by the next step: clone what must be kept.
        """
        if actions.shape != self.actions_t.shape:
            raise ValueError(f"actions must have shape {tuple(self.actions_t.shape)}, got {tuple(actions.shape)}")
        self.actions_t.copy_(actions)
        with wp.ScopedDevice(self.device):
            if self.graph is not None:
                wp.capture_launch(self.graph)
            else:
                self._step_graph_body()
        return self.obs_t, self.reward_t, self.done_t, self.info

    @property
    def info(self) -> dict:
        return {"time_out": self.time_out_t, "terminated": self.terminated_t, "history": self.history_t}

    def reset(self, mask: torch.Tensor | np.ndarray | None = None):
        """Reset the worlds in ``mask`` (bool, num_envs; all when None) and observe.

        Not captured: call it between steps (e.g. at start-up or to reset a subset for evaluation).
        Returns (obs, history) views.
        """
        with wp.ScopedDevice(self.device):
            if mask is None:
                self.done.fill_(1)
            else:
                m = torch.as_tensor(mask, device=self.done_t.device).to(torch.int32)
                if m.shape != self.done_t.shape:
                    raise ValueError(f"mask must have shape {tuple(self.done_t.shape)}, got {tuple(m.shape)}")
                self.done_t.copy_(m)
            self._reset_done(shift_actions=False, curriculum=False)
            self._refresh_reset_worlds()
            self._observe(only_reset=True)
            self.done.zero_()
        return self.obs_t, self.history_t

    def spread_episode_steps(self) -> None:
        """Move every world to a uniformly random step of its episode, in [0, max_episode_steps).

        For the start of training, so that time-outs, command resamples and terrain-level changes
        come spread over the iterations instead of for the whole batch at once; each world's first
        episode is shortened by its draw. The state is not otherwise touched. Not captured: call it
        between steps. Seeded by the env's seed.
        """
        with wp.ScopedDevice(self.device):
            wp.launch(reset_k.spread_episode_steps_kernel, dim=self.num_envs,
                      inputs=[self.cfg.seed, self.max_episode_steps], outputs=[self.episode_step])

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Copies of the env's full state, so that a resumed run continues the same trajectories."""
        return env_state.state_dict(self)

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore a :meth:`state_dict` (same env count and model)."""
        env_state.load_state_dict(self, state)

    def randomize_model(self) -> None:
        """Redraw the randomised model properties of every env (outside the step graph)."""
        with wp.ScopedDevice(self.device):
            self.randomizer.randomize_model()

    def max_command_x(self) -> float | None:
        """Upper bound of the forward command range [m/s] (host sync), or None without the command
        curriculum."""
        return self.command_curriculum.max_lin_vel_x()

    def mean_terrain_level(self) -> float | None:
        """Mean curriculum level over envs (host sync), or None on terrain without levels."""
        if self.terrain is None or not self.terrain.use_curriculum:
            return None
        return self.terrain.mean_level()

    def solver_usage(self) -> dict[str, float]:
        """Fill of MuJoCo-Warp's preallocated buffers after the last step (host sync).

        ``contacts``: contacts of all worlds / ``naconmax``; ``constraints``: the fullest world's
        constraint rows / ``njmax``. At 1.0 the buffer overflowed and contacts were dropped:
        raise ``SolverConfig.nconmax`` / ``njmax``.
        """
        d = self.solver.mjw_data
        return {
            "contacts": float(d.nacon.numpy()[0]) / d.naconmax,
            "constraints": float(d.nefc.numpy().max()) / d.njmax,
        }

    def episode_end_reasons(self) -> dict[str, torch.Tensor]:
        """Why each world's episode ended at the last step: (N,) bool masks in ``END_REASONS``
        order, one true per ended world.

        ``diverged`` (non-finite or exploding state), else ``trunk_contact`` (the trunk touched the
        terrain, when ``termination.base_contact`` is on), else ``tilt`` (the base tilted past
        ``termination.max_tilt_rad``), else ``time_out``, as the termination kernel decided them.
        Views on the device, no host sync.
        """
        return {name: self.end_reason_t == code for code, name in enumerate(END_REASONS, start=1)}

    def clamped_contacts(self) -> int:
        """Contacts whose depth was clamped (``SolverConfig.contact_depth_limit``) so far (host sync)."""
        return 0 if self.depth_limit is None else int(self.depth_limit.clamped_count.numpy()[0])

    def diverged_worlds(self) -> int:
        """Number of world resets caused by non-finite or exploding state so far (host sync)."""
        return int(self.diverged_count.numpy()[0])

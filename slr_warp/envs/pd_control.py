"""Actions and joint PD control of Go2Env: allocates once, launches the kernels of ``kernels/pd_control``."""

from __future__ import annotations

import numpy as np
import torch
import warp as wp

from slr_warp.envs.config import EnvConfig
from slr_warp.envs.feature import Feature
from slr_warp.envs.randomization import DomainRandomizer
from slr_warp.envs.scene import RobotLayout
from slr_warp.kernels import kinematics as kin_k
from slr_warp.kernels import pd_control as pd_k
from slr_warp.robots import go2


def joint_action_scales(cfg: EnvConfig) -> np.ndarray:
    """(12,) rad per unit action, tree order: ``action_scale``, times ``hip_action_scale`` on the
    hip (abduction) joints."""
    hip = np.array([name.endswith("_hip_joint") for name in go2.JOINT_NAMES])
    return np.where(hip, cfg.action_scale * cfg.hip_action_scale, cfg.action_scale).astype(np.float32)


class PDController(Feature):
    """The policy's actions, their history, and the PD loop that turns them into joint torques.

    Arrays (N envs, 12 actuated joints in tree order, float32 unless noted):
        actions, actions_prev, actions_prev2  (N, 12)  a_t, a_{t-1}, a_{t-2} [unit action]
        joint_targets, joint_targets_prev     (N, 12)  this and the previous policy step's targets [rad]
        joint_torques                         (N, 12)  last substep's clipped torque [N m]
        kp [N m/rad], kd [N m s/rad], motor_strength  (N, 12)  per env and joint (randomised at resets)
        delay                                 (N,) int32  substeps the previous targets still apply (randomised)
        default_joint_pos [rad], joint_action_scale [rad per unit action], effort_limit [N m]  (12,)

    ``actions_t`` is a torch view of ``actions``: the env copies the policy's actions into it.
    The external trunk force comes from ``randomizer``.
    """

    def __init__(self, cfg: EnvConfig, layout: RobotLayout, randomizer: DomainRandomizer, device: str):
        n = cfg.num_envs
        self.cfg = cfg
        self.layout = layout
        self.randomizer = randomizer
        self.num_envs = n
        self.device = device
        self.default_joint_pos = wp.array(go2.DEFAULT_JOINT_POS, dtype=float, device=device)
        self.joint_action_scale = wp.array(joint_action_scales(cfg), dtype=float, device=device)
        self.effort_limit = wp.array(go2.EFFORT_LIMIT, dtype=float, device=device)
        self.kp = wp.full((n, go2.JOINT_COUNT), cfg.kp, dtype=float, device=device)
        self.kd = wp.full((n, go2.JOINT_COUNT), cfg.kd, dtype=float, device=device)
        self.motor_strength = wp.full((n, go2.JOINT_COUNT), 1.0, dtype=float, device=device)
        self.delay = wp.zeros(n, dtype=wp.int32, device=device)
        zeros = lambda: wp.zeros((n, go2.JOINT_COUNT), dtype=float, device=device)  # noqa: E731
        self.actions = zeros()
        self.actions_prev = zeros()
        self.actions_prev2 = zeros()
        self.joint_targets = zeros()
        self.joint_targets_prev = zeros()
        self.joint_torques = zeros()
        self.actions_t: torch.Tensor = wp.to_torch(self.actions)

    def compute_targets(self) -> None:
        """Joint targets from a_t and a_{t-1} (clipped, filtered, scaled), once per policy step."""
        cfg = self.cfg
        wp.launch(
            pd_k.actions_to_targets_kernel,
            dim=(self.num_envs, go2.JOINT_COUNT),
            inputs=[
                self.actions, self.actions_prev, self.default_joint_pos, self.joint_action_scale,
                cfg.action_clip, cfg.action_filter,
            ],
            outputs=[self.joint_targets],
            device=self.device,
        )

    def apply_torques(self, state, control, substep: int) -> None:
        """PD torques of physics substep ``substep`` from Newton ``state`` into ``control.joint_f``
        (with the randomiser's external trunk force)."""
        lay, r = self.layout, self.randomizer
        wp.launch(
            pd_k.pd_torque_kernel,
            dim=(self.num_envs, go2.JOINT_COUNT),
            inputs=[
                state.joint_q, state.joint_qd, self.joint_targets, self.joint_targets_prev,
                self.delay, substep, r.external_force, r.external_force_left, self.kp, self.kd,
                self.motor_strength, self.effort_limit, lay.coord_stride, kin_k.FREE_JOINT_COORDS, lay.dof_stride,
                kin_k.FREE_JOINT_DOFS,
            ],
            outputs=[control.joint_f, self.joint_torques],
            device=self.device,
        )

    def hold_targets(self) -> None:
        """Keep this step's targets for the next step's delayed substeps."""
        wp.copy(self.joint_targets_prev, self.joint_targets)

    def shift_actions(self, done: wp.array, shift: bool) -> None:
        """Zero the action history of the worlds in ``done``; with ``shift`` move the others' on by one step."""
        wp.launch(
            pd_k.shift_actions_kernel,
            dim=(self.num_envs, go2.JOINT_COUNT),
            inputs=[self.actions, done, int(shift)],
            outputs=[self.actions_prev, self.actions_prev2],
            device=self.device,
        )

    def randomize(self, done: wp.array, step_counter: wp.array) -> None:
        """New gains, motor strength and delay for the worlds in ``done`` (``cfg.randomization``);
        their previous targets become the default pose."""
        cfg, r = self.cfg, self.cfg.randomization
        wp.launch(
            pd_k.randomize_actuation_kernel,
            dim=self.num_envs,
            inputs=[
                done, self.default_joint_pos, cfg.kp, cfg.kd,
                wp.vec4i(int(r.kp), int(r.kd), int(r.motor_strength), int(r.delay)),
                wp.vec2(*r.kp_factor), wp.vec2(*r.kd_factor), wp.vec2(*r.motor_strength_factor),
                wp.vec2i(*r.delay_steps), cfg.seed, step_counter,
            ],
            outputs=[self.kp, self.kd, self.motor_strength, self.delay, self.joint_targets_prev],
            device=self.device,
        )

    def restart(self) -> None:
        """Zero the action history and the held targets (as before the first step)."""
        for array in (self.actions, self.actions_prev, self.actions_prev2, self.joint_targets_prev):
            array.zero_()

    def carried_arrays(self) -> dict[str, wp.array]:
        return {
            "actions": self.actions, "actions_prev": self.actions_prev, "actions_prev2": self.actions_prev2,
            "kp": self.kp, "kd": self.kd, "motor_strength": self.motor_strength, "delay": self.delay,
            "joint_targets_prev": self.joint_targets_prev,
        }

"""Base, joint and foot state of Go2Env read from Newton's state: allocates once, launches the
kernels of ``kernels/kinematics``."""

from __future__ import annotations

import torch
import warp as wp

import newton
from slr_warp.envs.feature import Feature
from slr_warp.envs.scene import RobotLayout
from slr_warp.envs.terrain import HeightGrid
from slr_warp.kernels import kinematics as kin_k
from slr_warp.robots import go2


class Kinematics(Feature):
    """What the observation, rewards, terminations and privileged state read about each robot.

    Arrays (N envs; feet FL FR RL RR; b: base frame, w: world frame):
        base_pos (N,) vec3 [m, w]; base_quat (N,) quat; base_lin_vel_b (N,) vec3 [m/s];
        base_ang_vel_b (N,) vec3 [rad/s]; projected_gravity (N,) vec3 (unit gravity direction, b)
        end_base_pos (N,) vec3 [m, w]   base position at the end of the step, before resets
        base_height (N,) float32 [m]    above the terrain directly below the base
        joint_pos [rad], joint_vel [rad/s], joint_vel_prev [rad/s] (the previous step's)  (N, 12)
        foot_pos_w [m, w], foot_pos_b [m, b, from the base], foot_vel_b [m/s, b]  (N, 4) vec3
    Torch views: ``base_pos_t``, ``end_base_pos_t``, ``base_lin_vel_t``, ``base_ang_vel_t``.
    """

    def __init__(self, num_envs: int, model: newton.Model, layout: RobotLayout, height_grid: HeightGrid,
                 device: str):
        n = num_envs
        self.num_envs = n
        self.model = model
        self.layout = layout
        self.height_grid = height_grid
        self.device = device
        zeros = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
        self.base_pos = zeros(n, wp.vec3)
        self.end_base_pos = zeros(n, wp.vec3)
        self.base_quat = zeros(n, wp.quat)
        self.base_lin_vel_b = zeros(n, wp.vec3)
        self.base_ang_vel_b = zeros(n, wp.vec3)
        self.projected_gravity = zeros(n, wp.vec3)
        self.joint_pos = zeros((n, go2.JOINT_COUNT))
        self.joint_vel = zeros((n, go2.JOINT_COUNT))
        self.joint_vel_prev = zeros((n, go2.JOINT_COUNT))
        self.foot_bodies = wp.array(layout.foot_bodies, dtype=int, device=device)
        self.foot_pos_w = zeros((n, go2.FOOT_COUNT), wp.vec3)
        self.foot_pos_b = zeros((n, go2.FOOT_COUNT), wp.vec3)
        self.foot_vel_b = zeros((n, go2.FOOT_COUNT), wp.vec3)
        self.base_height = zeros(n)
        t = wp.to_torch
        self.base_pos_t: torch.Tensor = t(self.base_pos)
        self.end_base_pos_t: torch.Tensor = t(self.end_base_pos)
        self.base_lin_vel_t: torch.Tensor = t(self.base_lin_vel_b)
        self.base_ang_vel_t: torch.Tensor = t(self.base_ang_vel_b)

    def keep_joint_vel(self) -> None:
        """Keep the joint velocities of the step that is about to be replaced (for the joint acceleration)."""
        wp.copy(self.joint_vel_prev, self.joint_vel)

    def update(self, state) -> None:
        """Every array above but ``end_base_pos`` and ``joint_vel_prev``, from Newton ``state``."""
        lay = self.layout
        wp.launch(
            kin_k.base_state_kernel,
            dim=self.num_envs,
            inputs=[state.joint_q, state.joint_qd, lay.coord_stride, lay.dof_stride],
            outputs=[self.base_pos, self.base_quat, self.base_lin_vel_b, self.base_ang_vel_b, self.projected_gravity],
            device=self.device,
        )
        wp.launch(
            kin_k.joint_state_kernel,
            dim=(self.num_envs, go2.JOINT_COUNT),
            inputs=[state.joint_q, state.joint_qd, lay.coord_stride, lay.dof_stride],
            outputs=[self.joint_pos, self.joint_vel],
            device=self.device,
        )
        wp.launch(
            kin_k.foot_state_kernel,
            dim=(self.num_envs, go2.FOOT_COUNT),
            inputs=[
                state.body_q, state.body_qd, self.model.body_com, self.foot_bodies,
                lay.body_stride, lay.base_body, wp.vec3(*go2.FOOT_OFFSET),
            ],
            outputs=[self.foot_pos_w, self.foot_pos_b, self.foot_vel_b],
            device=self.device,
        )
        wp.launch(
            kin_k.base_height_terrain_kernel,
            dim=self.num_envs,
            inputs=[*self.height_grid.kernel_args(), self.base_pos],
            outputs=[self.base_height],
            device=self.device,
        )

    def keep_end_base_pos(self) -> None:
        """Keep the base position the step ended at, before resets move the base."""
        wp.copy(self.end_base_pos, self.base_pos)

    def restart(self) -> None:
        """Zero the joint velocities (as before the first step)."""
        self.joint_vel.zero_()
        self.joint_vel_prev.zero_()

    def carried_arrays(self) -> dict[str, wp.array]:
        # only joint_vel carries (the joint acceleration reads it); the rest derives from the state
        # and is kept so that a restored env reads exactly as it did
        return {
            "joint_vel": self.joint_vel, "base_pos": self.base_pos, "base_quat": self.base_quat,
            "base_lin_vel_b": self.base_lin_vel_b, "base_ang_vel_b": self.base_ang_vel_b,
            "projected_gravity": self.projected_gravity, "base_height": self.base_height,
            "end_base_pos": self.end_base_pos, "joint_pos": self.joint_pos, "foot_pos_w": self.foot_pos_w,
            "foot_pos_b": self.foot_pos_b, "foot_vel_b": self.foot_vel_b,
        }

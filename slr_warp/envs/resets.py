"""Episode ends and world resets of Go2Env: allocates once, launches the kernels of ``kernels/resets``."""

from __future__ import annotations

import math

import torch
import warp as wp

from slr_warp.envs.config import EnvConfig
from slr_warp.envs.feature import Feature
from slr_warp.envs.scene import RobotLayout
from slr_warp.kernels import resets as reset_k
from slr_warp.kernels.resets import END_REASONS


class Episodes(Feature):
    """Each world's episode: its step count, why and when it ends, and its fresh start.

    Arrays (N envs, int32 unless noted; torch views ``<name>_t``):
        episode_step  (N,)  policy steps since the world's last reset
        done          (N,)  1 where the episode ended this step (terminated or time_out)
        terminated, time_out, diverged  (N,)  the flags behind ``done`` (diverged: non-finite or
                            exploding state, also counted as terminated)
        end_reason    (N,)  0, or 1 + the index in ``END_REASONS`` of why the episode ended
        diverged_count (1,) int  worlds reset for diverging so far
        world_mask    (N + 1,) bool  the worlds the solver and the terrain curriculum act on
        spawn_origin  (N,) wp.vec3 [m]  where each world respawns (its terrain cell, else 0)
    """

    def __init__(self, cfg: EnvConfig, layout: RobotLayout, spawn_origin: wp.array | None, device: str):
        n = cfg.num_envs
        self.cfg = cfg
        self.layout = layout
        self.num_envs = n
        self.device = device
        zeros = lambda shape, dtype=wp.int32: wp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
        self.spawn_origin = zeros(n, wp.vec3) if spawn_origin is None else spawn_origin
        self.episode_step = zeros(n)
        self.terminated = zeros(n)
        self.time_out = zeros(n)
        self.diverged = zeros(n)
        self.end_reason = zeros(n)
        self.done = zeros(n)
        self.diverged_count = zeros(1, int)
        self.world_mask = zeros(n + 1, wp.bool)
        t = wp.to_torch
        self.episode_step_t: torch.Tensor = t(self.episode_step)
        self.done_t: torch.Tensor = t(self.done)
        self.terminated_t: torch.Tensor = t(self.terminated)
        self.time_out_t: torch.Tensor = t(self.time_out)
        self.end_reason_t: torch.Tensor = t(self.end_reason)
        self.diverged_count_t: torch.Tensor = t(self.diverged_count)

    def terminate(self, state, projected_gravity: wp.array, trunk_contact: wp.array) -> None:
        """Advance the episode steps and decide which worlds end now (``done`` and the flags)."""
        lay, t = self.layout, self.cfg.termination
        wp.launch(
            reset_k.termination_kernel,
            dim=self.num_envs,
            inputs=[
                state.joint_q, state.joint_qd, lay.coord_stride, lay.dof_stride,
                projected_gravity, trunk_contact, int(t.base_contact), math.cos(t.max_tilt_rad),
                t.max_joint_speed, t.max_base_speed, self.cfg.max_episode_steps,
            ],
            outputs=[self.episode_step, self.terminated, self.time_out, self.diverged, self.done, self.end_reason,
                     self.diverged_count],
            device=self.device,
        )

    def update_terrain_curriculum(self, terrain, body_q: wp.array, commands_2d: wp.array) -> None:
        """Move the worlds that ended (not the diverged ones) up or down a terrain level."""
        wp.launch(reset_k.curriculum_mask_kernel, dim=self.num_envs, inputs=[self.done, self.diverged],
                  outputs=[self.world_mask], device=self.device)
        terrain.update_curriculum(self.world_mask[: self.num_envs], body_q, commands_2d)

    def reset_state(self, state, default_joint_pos: wp.array, step_counter: wp.array) -> None:
        """A fresh randomised initial state (``cfg.init_state``) in Newton ``state`` for the worlds in
        ``done``, their episode step 0, and ``world_mask`` set to them."""
        lay, init = self.layout, self.cfg.init_state
        wp.launch(
            reset_k.reset_state_kernel,
            dim=self.num_envs,
            inputs=[
                self.done, self.spawn_origin, default_joint_pos, init.spawn_height, init.spawn_height_jitter,
                init.xy_offset, int(init.randomize_yaw), int(init.random_orientation), wp.vec2(*init.joint_pos_factor),
                init.base_lin_vel, init.base_ang_vel, lay.coord_stride, lay.dof_stride, self.cfg.seed, step_counter,
            ],
            outputs=[state.joint_q, state.joint_qd, self.episode_step, self.world_mask],
            device=self.device,
        )

    def mark(self, mask: torch.Tensor | None) -> None:
        """Set ``done`` to ``mask`` (bool, N; every world when None), for a reset between steps."""
        if mask is None:
            self.done.fill_(1)
            return
        m = torch.as_tensor(mask, device=self.done_t.device).to(torch.int32)
        if m.shape != self.done_t.shape:
            raise ValueError(f"mask must have shape {tuple(self.done_t.shape)}, got {tuple(m.shape)}")
        self.done_t.copy_(m)

    def unmark(self) -> None:
        """Clear ``done`` after a reset between steps: no world has ended when the next step starts."""
        self.done.zero_()

    def spread_episode_steps(self) -> None:
        """Every world to a uniform draw of its episode step in [0, max_episode_steps), seeded by the env's seed."""
        wp.launch(reset_k.spread_episode_steps_kernel, dim=self.num_envs,
                  inputs=[self.cfg.seed, self.cfg.max_episode_steps], outputs=[self.episode_step], device=self.device)

    def end_reasons(self) -> dict[str, torch.Tensor]:
        """(N,) bool masks in ``END_REASONS`` order, one true per world whose episode ended at the last step."""
        return {name: self.end_reason_t == code for code, name in enumerate(END_REASONS, start=1)}

    def diverged_worlds(self) -> int:
        """Worlds reset for diverging so far (host sync)."""
        return int(self.diverged_count.numpy()[0])

    def restart(self) -> None:
        """Zero the episode steps and the divergence count (as before the first step)."""
        self.episode_step.zero_()
        self.diverged_count.zero_()

    def carried_arrays(self) -> dict[str, wp.array]:
        return {"episode_step": self.episode_step, "diverged_count": self.diverged_count,
                "spawn_origin": self.spawn_origin}

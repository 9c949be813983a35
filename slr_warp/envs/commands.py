"""Velocity commands of Go2Env: allocates once, launches the kernels of ``kernels/commands``."""

from __future__ import annotations

import torch
import warp as wp

from slr_warp.envs.command_curriculum import CommandCurriculum
from slr_warp.envs.config import EnvConfig
from slr_warp.envs.feature import Feature
from slr_warp.kernels import commands as cmd_k


class CommandGenerator(Feature):
    """Per-env commands (vx [m/s], vy [m/s], yaw rate [rad/s]) in the base frame: resampled on a
    timer, steered by the heading controller, widened by the command curriculum, or set from outside.

    Arrays (N envs):
        commands        (N,) wp.vec3  the current command (``commands_t``: torch view, (N, 3))
        heading_target  (N,) float32  target heading in heading mode [rad]
    ``curriculum`` holds the device-side ranges the resampling draws vx and vy from.
    """

    def __init__(self, cfg: EnvConfig, device: str):
        n = cfg.num_envs
        self.cfg = cfg
        self.num_envs = n
        self.device = device
        self.commands = wp.zeros(n, dtype=wp.vec3, device=device)
        self.heading_target = wp.zeros(n, dtype=float, device=device)
        self.curriculum = CommandCurriculum(
            cfg.commands, cfg.max_episode_steps, cfg.episode_length_s, cfg.rewards.tracking_lin_vel, device=device
        )
        self.commands_t: torch.Tensor = wp.to_torch(self.commands)
        self.commands_2d = wp.from_torch(self.commands_t)  # (N, 3) float32, for the terrain curriculum

    @property
    def resample_interval(self) -> int:
        """Resampling period in policy steps; 0 (never) when ``resample_time_s <= 0``."""
        t = self.cfg.commands.resample_time_s
        return 0 if t <= 0 else max(1, round(t / self.cfg.policy_dt))

    def update(self, base_quat: wp.array, episode_step: wp.array, step_counter: wp.array, done: wp.array,
               only_reset: bool = False) -> None:
        """Resample the due commands (every world at episode step 0) and steer the yaw rate in heading
        mode; with ``only_reset`` just the worlds in ``done``."""
        c = self.cfg.commands
        wp.launch(
            cmd_k.command_kernel,
            dim=self.num_envs,
            inputs=[
                base_quat, episode_step, self.resample_interval,
                self.curriculum.ranges, wp.vec2(*c.ang_vel_yaw), wp.vec2(*c.heading),
                int(c.heading_mode), c.heading_gain, c.yaw_rate_limit, c.min_lin_vel_norm, self.cfg.seed,
                step_counter, done, int(only_reset),
            ],
            outputs=[self.commands, self.heading_target],
            device=self.device,
        )

    def update_curriculum(self, term_totals: wp.array, reset_count: wp.array, step_counter: wp.array) -> None:
        """Let the command curriculum judge this step's finished episodes (see :class:`CommandCurriculum`)."""
        self.curriculum.update(term_totals, reset_count, step_counter)

    def set(self, commands: torch.Tensor, mask: torch.Tensor | None) -> wp.array:
        """Write ``commands`` (N, 3) to the worlds in ``mask`` (all when None), between steps; returns
        the mask as (N,) int32 (1: set)."""
        n = self.num_envs
        cmd = torch.as_tensor(commands, dtype=torch.float32, device=self.commands_t.device).reshape(n, 3)
        m = torch.ones(n, dtype=torch.int32, device=cmd.device) if mask is None else \
            torch.as_tensor(mask, device=cmd.device).to(torch.int32).reshape(n).contiguous()
        self.commands_t.copy_(torch.where(m[:, None] != 0, cmd, self.commands_t))
        return wp.from_torch(m)

    def restart(self) -> None:
        """Zero the commands and set the curriculum's ranges back to the configured ones."""
        self.commands.zero_()
        self.heading_target.zero_()
        self.curriculum.restart()

    def carried_arrays(self) -> dict[str, wp.array]:
        return {"commands": self.commands, "heading_target": self.heading_target, **self.curriculum.carried_arrays()}

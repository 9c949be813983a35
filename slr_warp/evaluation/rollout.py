"""Shared pieces of the evaluation rollouts: env configs and scripted commands.

Evaluation envs start from :func:`slr_warp.envs.config.go2_eval_env` (no observation noise, no
domain randomisation, no pushes or external forces, nominal initial pose) and then fix what a
protocol needs: the number of envs, an episode long enough that no time-out interrupts a
measurement, no random spawn yaw, and how commands are given:

* ``scripted_commands_config``: heading mode off and a resampling interval longer than the
  episode, so the env never changes a command by itself except when an env is reset (its
  command is redrawn then); the caller writes commands with :func:`set_commands`.
* ``straight_walk_config``: every env walks at a fixed ``vx`` along world +x; the env's own
  heading controller (target heading 0) steers the yaw rate.
"""

from __future__ import annotations

import dataclasses
import math

import torch
from torch import Tensor

from slr_warp.envs.config import EnvConfig, go2_eval_env

__all__ = [
    "duration_steps", "evaluation_config", "scripted_commands_config", "set_commands",
    "straight_walk_config", "yaw_of_quat",
]


def evaluation_config(env_cfg: EnvConfig, num_envs: int, *, seed: int, duration_s: float,
                      xy_offset: float = 0.0) -> EnvConfig:
    """``go2_eval_env(env_cfg)`` for ``num_envs`` envs whose episodes outlast ``duration_s`` [s].

    ``xy_offset`` [m]: uniform spawn offset in x and y (0 in ``go2_eval_env``), to vary trials
    that would otherwise be identical. The spawn yaw is 0 (facing +x).
    """
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if not duration_s > 0.0:
        raise ValueError(f"duration must be positive, got {duration_s}")
    cfg = go2_eval_env(env_cfg)
    return dataclasses.replace(
        cfg,
        num_envs=int(num_envs),
        seed=int(seed),
        episode_length_s=float(duration_s) + 1.0,
        init_state=dataclasses.replace(cfg.init_state, randomize_yaw=False, xy_offset=float(xy_offset)),
    )


def scripted_commands_config(cfg: EnvConfig) -> EnvConfig:
    """``cfg`` with heading mode off and no timed resampling within an episode."""
    commands = dataclasses.replace(
        cfg.commands, heading_mode=False, resample_time_s=cfg.episode_length_s + 10.0, min_lin_vel_norm=0.0
    )
    return dataclasses.replace(cfg, commands=commands)


def straight_walk_config(cfg: EnvConfig, speed: float) -> EnvConfig:
    """``cfg`` commanding ``vx = speed`` [m/s], ``vy = 0`` and heading 0 (world +x) to every env."""
    commands = dataclasses.replace(
        cfg.commands, heading_mode=True, heading=(0.0, 0.0), lin_vel_x=(speed, speed), lin_vel_y=(0.0, 0.0),
        ang_vel_yaw=(0.0, 0.0), min_lin_vel_norm=0.0, resample_time_s=cfg.episode_length_s + 10.0,
    )
    return dataclasses.replace(cfg, commands=commands)


def set_commands(env, commands: Tensor, mask: Tensor | None = None) -> None:
    """Give envs new commands (vx [m/s], vy [m/s], yaw rate [rad/s]), seen by the next action.

    ``Go2Env.set_commands`` also patches the current observation and history (every history row
    of an env that was just reset, as if it had been reset with the new command).

    Args:
        env: a ``Go2Env`` built with :func:`scripted_commands_config`.
        commands: (N, 3) float on the env's device.
        mask: (N,) bool: only these envs change; all when None.
    """
    env.set_commands(commands, mask)


def yaw_of_quat(quat_xyzw: Tensor) -> Tensor:
    """Yaw [rad] of the body x axis from (N, 4) quaternions (x, y, z, w)."""
    x, y, z, w = quat_xyzw.unbind(-1)
    fwd_x = 1.0 - 2.0 * (y * y + z * z)
    fwd_y = 2.0 * (x * y + w * z)
    return torch.atan2(fwd_y, fwd_x)


def duration_steps(duration_s: float, policy_dt: float) -> int:
    """Policy steps in ``duration_s`` [s] (rounded, at least 1)."""
    return max(1, int(math.floor(duration_s / policy_dt + 0.5)))

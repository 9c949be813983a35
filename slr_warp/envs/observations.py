"""The policy's observation o_t and its history: allocates once, launches the kernels of
``kernels/observations``."""

from __future__ import annotations

import numpy as np
import torch
import warp as wp

from slr_warp.envs.config import EnvConfig
from slr_warp.envs.feature import Feature
from slr_warp.envs.scene import RobotLayout
from slr_warp.kernels import observations as obs_k

OBS_DIM = obs_k.OBS_DIM
OBS_SLICES = obs_k.OBS_SLICES


def observation_scales(cfg: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension scale and noise amplitude (45 each) of o_t for ``cfg.observations``, laid
    out by ``OBS_SLICES``; the yaw-rate command has its own scale."""
    o = cfg.observations
    per_term = {  # term -> (scale, noise amplitude in scaled units)
        "base_ang_vel": (o.ang_vel_scale, o.noise_ang_vel),
        "projected_gravity": (1.0, o.noise_gravity),
        "commands": ([o.lin_vel_cmd_scale, o.lin_vel_cmd_scale, o.yaw_cmd_scale], 0.0),
        "joint_pos": (o.joint_pos_scale, o.noise_joint_pos),
        "joint_vel": (o.joint_vel_scale, o.noise_joint_vel),
        "last_actions": (1.0, 0.0),
    }
    scales, noise = np.zeros(OBS_DIM, np.float32), np.zeros(OBS_DIM, np.float32)
    for name, part in OBS_SLICES.items():
        scales[part], noise[part] = per_term[name]
    return scales, noise


class Observations(Feature):
    """o_t and the H most recent observations, oldest first (layout: ``kernels/observations.py``).

    Arrays (N envs, float32):
        obs      (N, 45)     o_t, scaled, noisy (if configured) and clipped (``obs_t``: torch view)
        history  (N, H, 45)  o^H, newest last, at a fixed address (``history_t``: torch view)
        obs_scales, obs_noise  (45,)  per-dimension scale and noise amplitude (``observation_scales``)
    """

    def __init__(self, cfg: EnvConfig, layout: RobotLayout, device: str):
        n = cfg.num_envs
        self.cfg = cfg
        self.layout = layout
        self.num_envs = n
        self.device = device
        scales, noise = observation_scales(cfg)
        self.obs_scales = wp.array(scales, dtype=float, device=device)
        self.obs_noise = wp.array(noise, dtype=float, device=device)
        self.obs = wp.zeros((n, OBS_DIM), dtype=float, device=device)
        self.history = wp.zeros((n, cfg.observations.history_length, OBS_DIM), dtype=float, device=device)
        self.obs_t: torch.Tensor = wp.to_torch(self.obs)
        self.history_t: torch.Tensor = wp.to_torch(self.history)

    def observe(self, base_ang_vel_b: wp.array, projected_gravity: wp.array, commands: wp.array, state,
                default_joint_pos: wp.array, last_actions: wp.array, step_counter: wp.array, done: wp.array,
                only_reset: bool = False) -> None:
        """Write o_t from the base state, commands, Newton ``state``'s joints and a_{t-1}, and push it
        into the history (every row for the worlds in ``done``); with ``only_reset`` just the worlds in
        ``done``."""
        lay, o = self.layout, self.cfg.observations
        wp.launch(
            obs_k.observation_kernel,
            dim=(self.num_envs, OBS_DIM),
            inputs=[
                base_ang_vel_b, projected_gravity, commands, state.joint_q,
                state.joint_qd, default_joint_pos, last_actions, lay.coord_stride,
                lay.dof_stride, self.obs_scales, self.obs_noise, int(o.add_noise), o.clip, self.cfg.seed,
                step_counter, done, int(only_reset),
            ],
            outputs=[self.obs],
            device=self.device,
        )
        wp.launch(
            obs_k.history_push_kernel,
            dim=(self.num_envs, OBS_DIM),
            inputs=[self.obs, done, int(only_reset)],
            outputs=[self.history],
            device=self.device,
        )

    def show_commands(self, commands: wp.array, mask: wp.array, episode_step: wp.array) -> None:
        """Commands set between steps for the worlds in ``mask`` ((N,) int32), seen at once: written
        into o_t and the newest history row (every row for a world at episode step 0)."""
        o = self.cfg.observations
        wp.launch(
            obs_k.command_block_kernel,
            dim=self.num_envs,
            inputs=[commands, mask, episode_step, o.lin_vel_cmd_scale, o.yaw_cmd_scale],
            outputs=[self.obs, self.history],
            device=self.device,
        )

    def carried_arrays(self) -> dict[str, wp.array]:
        return {"obs": self.obs, "history": self.history}

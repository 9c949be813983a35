"""The planar command ranges on the device and the curriculum that widens them."""

from __future__ import annotations

import numpy as np
import warp as wp

from slr_warp.envs.config import CommandConfig
from slr_warp.kernels import commands as cmd_k
from slr_warp.kernels.reward_terms import REWARD_TERMS

TRACKED_TERM = "tracking_lin_vel"


class CommandCurriculum:
    """``ranges`` (2,) wp.vec2: the (min, max) of vx and vy [m/s] the command kernel samples from.

    ``update`` launches one thread per step (captured with the step) that tallies the finished
    episodes' tracking reward and, once per ``interval`` steps, widens the ranges: see
    :func:`slr_warp.kernels.commands.command_curriculum_kernel`. With the curriculum off the
    ranges stay the configured ones.
    """

    def __init__(self, commands: CommandConfig, interval: int, episode_length_s: float, tracking_weight: float,
                 device: wp.DeviceLike = None):
        """``interval``: policy steps between checks (one episode length, ``episode_length_s``
        seconds); ``tracking_weight``: the weight of the linear-velocity tracking reward, its
        largest mean per second of episode."""
        if interval < 1:
            raise ValueError(f"the command curriculum's interval must be >= 1 policy step, got {interval}")
        self.cfg = commands
        self.interval = int(interval)
        self.episode_length_s = float(episode_length_s)
        self.threshold = commands.curriculum_threshold * float(tracking_weight)
        self.term_index = REWARD_TERMS.index(TRACKED_TERM)
        self._start = np.array([self.cfg.lin_vel_x, self.cfg.lin_vel_y], dtype=np.float32)
        self.ranges = wp.array(self._start, dtype=wp.vec2, device=device)
        self.tally = wp.zeros(2, dtype=float, device=device)  # (episode sum, episodes) since the last check

    def restart(self) -> None:
        """Set the ranges back to the configured starting ranges."""
        self.ranges.assign(wp.array(self._start, dtype=wp.vec2, device=self.ranges.device))
        self.tally.zero_()

    def update(self, term_totals: wp.array, reset_count: wp.array, step_counter: wp.array) -> None:
        """Tally this step's finished episodes; on a check step widen the ranges if they tracked well.

        ``term_totals`` (K,): summed episode rewards per term of the ``reset_count[0]`` envs that
        finished this step (:attr:`RewardComputer.term_totals`)."""
        if not self.cfg.curriculum:
            return
        c = self.cfg
        wp.launch(
            cmd_k.command_curriculum_kernel,
            dim=1,
            inputs=[
                term_totals, reset_count, step_counter, self.interval, self.term_index, self.episode_length_s,
                self.threshold, c.curriculum_step, wp.vec2(*c.curriculum_max_lin_vel_x),
                wp.vec2(*c.curriculum_max_lin_vel_y),
            ],
            outputs=[self.tally, self.ranges],
            device=self.ranges.device,
        )

    def carried_arrays(self) -> dict[str, wp.array]:
        return {"command_ranges": self.ranges, "command_curriculum_tally": self.tally}

    def max_lin_vel_x(self) -> float | None:
        """Upper bound of the forward command range [m/s] (host sync), or None with the curriculum off."""
        if not self.cfg.curriculum:
            return None
        return float(self.ranges.numpy()[0, 1])

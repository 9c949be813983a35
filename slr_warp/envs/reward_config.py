"""Reward weights and shaping constants of the SLR locomotion task.

Defaults are the paper's appendix Table A1 (scales are multiplied by the policy
dt inside the reward kernel, as legged_gym does). Where the authors' released
code differs from the table, the field's comment says so; every such value is
a plain field so it can be changed or grid-searched.
"""

from __future__ import annotations

import dataclasses

import numpy as np

# Fixed order of the reward terms: the column order of the per-term buffers
# (N, K) written by `slr_warp.kernels.rewards` and of `RewardConfig.weights()`.
# Names follow legged_gym's `_reward_<name>` so logs read `rew_<name>`.
REWARD_TERMS: tuple[str, ...] = (
    "power",  # sum_j |tau_j| |qdot_j|                           [W]
    "tracking_lin_vel",  # exp(-||v_cmd_xy - v_xy||^2 / sigma), body frame
    "tracking_ang_vel",  # exp(-(w_cmd_yaw - w_z)^2 / sigma)
    "lin_vel_z",  # v_z^2                                          [m^2/s^2]
    "ang_vel_xy",  # ||w_xy||^2                                    [rad^2/s^2]
    "joint_acc",  # ||qddot||^2, qddot = (qdot - qdot_prev) / dt  [rad^2/s^4]
    "base_height",  # (h_target - h)^2, h above local terrain      [m^2]
    "joint_torques",  # ||tau||^2                                  [N^2 m^2]
    "action_rate",  # ||a_t - a_{t-1}||^2
    "action_smoothness",  # ||a_t - 2 a_{t-1} + a_{t-2}||^2
    "foot_clearance",  # sum_i (p_z_target - p_z_i)^2 ||v_xy_i||, body frame
    "orientation",  # ||g_xy||^2 of the projected gravity (unit vector)
)


@dataclasses.dataclass
class RewardConfig:
    """Weights (one field per name in `REWARD_TERMS`) and shaping constants.

    A weight of exactly 0 disables its term: the kernel does not evaluate it
    and writes 0 into its column.
    """

    # --- weights, per second of simulated time (multiplied by policy dt) ---
    power: float = -2e-5
    tracking_lin_vel: float = 1.0
    tracking_ang_vel: float = 0.5
    lin_vel_z: float = -2.0
    ang_vel_xy: float = -0.05
    joint_acc: float = -2.5e-7
    base_height: float = -10.0
    # Table A1 lists "-||tau||^2" with weight 1 (i.e. a penalty); the released
    # code sets this scale to 0, which is what we use by default.
    joint_torques: float = 0.0
    action_rate: float = -0.01
    action_smoothness: float = -0.01
    # Table A1: -0.01; the released code uses -0.5 (see released_code_rewards()).
    foot_clearance: float = -0.01
    orientation: float = -0.2

    # --- shaping constants ---
    tracking_sigma: float = 0.25
    """Shaping scale sigma of both tracking terms [m^2/s^2 resp. rad^2/s^2]."""
    base_height_target: float = 0.32
    """Desired base height above the local terrain [m] (released code; the paper gives no number)."""
    foot_clearance_target: float = -0.22
    """Desired foot z in the base frame [m] (released code; negative: below the base)."""

    # Clip the total reward of each step at zero. The released code does this
    # (legged_gym's `only_positive_rewards`), and the paper's curves come from
    # that code, so it is the default: with many penalty terms an early policy
    # would otherwise collect mostly negative reward and learn to end episodes
    # early instead of walking. Set False for the unclipped sum of Table A1.
    only_positive_rewards: bool = True

    def weights(self) -> np.ndarray:
        """Weights in `REWARD_TERMS` order, shape (K,), float32 (not yet dt-scaled)."""
        return np.array([getattr(self, name) for name in REWARD_TERMS], dtype=np.float32)

    def enabled_terms(self) -> tuple[str, ...]:
        """Names of the terms with a non-zero weight, in `REWARD_TERMS` order."""
        return tuple(name for name in REWARD_TERMS if getattr(self, name) != 0.0)


def paper_rewards() -> RewardConfig:
    """The paper's reward set (appendix Table A1; joint torques 0 as in the released code)."""
    return RewardConfig()


def released_code_rewards() -> RewardConfig:
    """Table A1 with the released code's foot clearance weight (-0.5) instead of -0.01."""
    cfg = paper_rewards()
    cfg.foot_clearance = -0.5
    return cfg

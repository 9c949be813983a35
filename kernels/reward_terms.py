"""The reward table: one row per term (name, default weight, what it reads), in the column order
of the per-term buffers. Each row's function is ``reward_<name>`` in ``kernels/rewards.py``; this
module needs no Warp, so configs and command lines can read the table without loading it."""

from __future__ import annotations

from typing import NamedTuple


class RewardTerm(NamedTuple):
    """One reward term: its name (``env.rewards.<name>``, logged as ``episode/rew_<name>``; its
    function is ``reward_<name>``), its default weight per second of simulated time, and the
    ``RewardInputs`` fields it reads."""

    name: str
    weight: float
    reads: tuple[str, ...]


TERMS: tuple[RewardTerm, ...] = (
    RewardTerm("power", -2e-5, ("joint_torque", "joint_vel")),
    RewardTerm("tracking_lin_vel", 1.0, ("commands", "base_lin_vel_b", "tracking_sigma")),
    RewardTerm("tracking_ang_vel", 0.5, ("commands", "base_ang_vel_b", "tracking_sigma")),
    RewardTerm("lin_vel_z", -2.0, ("base_lin_vel_b",)),
    RewardTerm("ang_vel_xy", -0.05, ("base_ang_vel_b",)),
    RewardTerm("joint_acc", -2.5e-7, ("joint_vel", "joint_vel_prev", "joint_acc_dt")),
    RewardTerm("base_height", -10.0, ("base_height", "base_height_target")),
    # Table A1 lists -||tau||^2 with weight 1; the released code sets 0, as here.
    RewardTerm("joint_torques", 0.0, ("joint_torque",)),
    RewardTerm("action_rate", -0.01, ("actions", "actions_prev")),
    RewardTerm("action_smoothness", -0.01, ("actions", "actions_prev", "actions_prev2")),
    # Table A1: -0.01; the released code: -0.5 (slr_warp.envs.rewards.released_code_rewards).
    RewardTerm("foot_clearance", -0.01, ("foot_pos_b", "foot_vel_b", "foot_clearance_target")),
    RewardTerm("orientation", -0.2, ("projected_gravity",)),
)
"""Every reward term, in the column order of the per-term buffers."""

REWARD_TERMS: tuple[str, ...] = tuple(t.name for t in TERMS)

"""The reward table: one row per term (name, default weight, the inputs it reads, its parameters
and the state it keeps), in the column order of the per-term buffers. Each row's function is
``reward_<name>`` in ``kernels/rewards.py``; the row's parameters and state become fields of the
struct the functions read, its weight and parameters fields of the reward config. This module needs
no Warp, so configs and command lines can read the table without loading it."""

from __future__ import annotations

from typing import NamedTuple


class RewardParam(NamedTuple):
    """A term's constant: the config field ``env.rewards.<name>`` (``default``; ``valid``: the values
    it may take, ``"any"``, ``"> 0"`` or ``">= 0"``) and the float ``s.<name>`` its function reads.
    Terms that share a constant list the same one."""

    name: str
    default: float
    valid: str
    doc: str


class TermState(NamedTuple):
    """An array a term keeps from step to step, ``s.<name>``: the shape of the 2-D input ``like``
    (one value per env and foot, say), ``dtype`` ``"float32"`` or ``"int32"``. It is zero before the
    first step and at the start of every episode, and saved with the env state (as ``<name>``)
    while the term's weight is not 0; a term whose weight is 0 is not evaluated and keeps none."""

    name: str
    dtype: str
    like: str


class RewardTerm(NamedTuple):
    """One reward term: its name (``env.rewards.<name>``, logged as ``episode/rew_<name>``; its
    function is ``reward_<name>``), its default weight per second of simulated time, the
    ``RewardInputs`` fields it reads, its parameters and its state."""

    name: str
    weight: float
    reads: tuple[str, ...]
    params: tuple[RewardParam, ...] = ()
    state: tuple[TermState, ...] = ()


TRACKING_SIGMA = RewardParam("tracking_sigma", 0.25, "> 0",
                             "shaping scale sigma of both tracking terms [m^2/s^2 resp. rad^2/s^2]")

TERMS: tuple[RewardTerm, ...] = (
    RewardTerm("power", -2e-5, ("joint_torque", "joint_vel")),
    RewardTerm("tracking_lin_vel", 1.0, ("commands", "base_lin_vel_b"), (TRACKING_SIGMA,)),
    RewardTerm("tracking_ang_vel", 0.5, ("commands", "base_ang_vel_b"), (TRACKING_SIGMA,)),
    RewardTerm("lin_vel_z", -2.0, ("base_lin_vel_b",)),
    RewardTerm("ang_vel_xy", -0.05, ("base_ang_vel_b",)),
    RewardTerm("joint_acc", -2.5e-7, ("joint_vel", "joint_vel_prev", "joint_acc_dt")),
    RewardTerm("base_height", -10.0, ("base_height",), (RewardParam(
        "base_height_target", 0.32, "> 0",
        "desired base height above the local terrain [m] (released code; the paper gives no number)"),)),
    # Table A1 lists -||tau||^2 with weight 1; the released code sets 0, as here.
    RewardTerm("joint_torques", 0.0, ("joint_torque",)),
    RewardTerm("action_rate", -0.01, ("actions", "actions_prev")),
    RewardTerm("action_smoothness", -0.01, ("actions", "actions_prev", "actions_prev2")),
    # Table A1: -0.01; the released code: -0.5 (slr_warp.envs.rewards.released_code_rewards).
    RewardTerm("foot_clearance", -0.01, ("foot_pos_b", "foot_vel_b"), (RewardParam(
        "foot_clearance_target", -0.22, "any",
        "desired foot z in the base frame [m] (released code; negative: below the base)"),)),
    RewardTerm("orientation", -0.2, ("projected_gravity",)),
    # legged_gym's feet air time; not in Table A1, so off by default.
    RewardTerm(
        "feet_air_time", 0.0, ("foot_contact", "commands", "policy_dt"),
        (RewardParam("air_time_target", 0.5, ">= 0", "air time [s] a foot's step is rewarded beyond"),
         RewardParam("air_time_min_command", 0.1, ">= 0",
                     "planar command speed [m/s] at or below which the term pays nothing")),
        (TermState("air_time", "float32", "foot_contact"), TermState("last_foot_contact", "int32", "foot_contact")),
    ),
)
"""Every reward term, in the column order of the per-term buffers; new terms go at the end (an older
run's saved episode sums then fill the first columns)."""

REWARD_TERMS: tuple[str, ...] = tuple(t.name for t in TERMS)


def table_params(terms: tuple[RewardTerm, ...]) -> tuple[RewardParam, ...]:
    """The parameters of ``terms``, each once, in the order they first appear."""
    out: dict[str, RewardParam] = {}
    for term in terms:
        for param in term.params:
            out.setdefault(param.name, param)
    return tuple(out.values())


PARAMS: tuple[RewardParam, ...] = table_params(TERMS)
"""Every parameter of the table, each once: one config field each."""

"""Reward terms of the SLR task: one ``@wp.func`` here and one row of ``reward_terms.TERMS`` per term.

Each term function returns the raw (unweighted) value for one env from the step's
:class:`RewardInputs`. The fused kernel :data:`compute_rewards`, generated from :data:`TERMS` by :func:`reward_kernel`,
evaluates every term whose weight is not 0, multiplies it by ``weight * dt_policy`` (legged_gym
scales its reward weights by the policy dt), writes that into the per-term buffer and adds it to
the total; the column order is the table's. The weights' defaults are the paper's appendix
Table A1; :class:`slr_warp.envs.rewards.RewardConfig` gets one field per row.

Velocities of the base are in the base (body) frame, as legged_gym uses ``base_lin_vel`` /
``base_ang_vel``; foot positions and velocities are relative to the base, in the base frame.

Adding a term: write ``reward_<name>(s: RewardInputs, env: int) -> float`` here and add its row
to ``TERMS`` in ``kernels/reward_terms.py``; it is then evaluated, configurable as ``env.rewards.<name>`` and logged as
``episode/rew_<name>``. The row's parameters (``RewardParam``) and state (``TermState``) become
fields of :class:`RewardInputs` (``s.<name>``) and its parameters fields of the reward config.
"""

from __future__ import annotations

from typing import Any

import warp as wp

from .reward_terms import TERMS, RewardTerm, table_params


class RewardInputs:
    """What the terms read for N envs, J joints, F feet: the env's arrays (allocated once by the
    env) and step constants below, then one float per table parameter and one array per term state
    (``reward_terms.py``)."""

    base_lin_vel_b: wp.array(dtype=wp.vec3)  # (N,) [m/s]
    base_ang_vel_b: wp.array(dtype=wp.vec3)  # (N,) [rad/s]
    projected_gravity: wp.array(dtype=wp.vec3)  # (N,) unit gravity direction, body frame
    commands: wp.array(dtype=wp.vec3)  # (N,) vx [m/s], vy [m/s], yaw rate [rad/s]
    base_height: wp.array(dtype=float)  # (N,) [m] above the local terrain
    joint_vel: wp.array2d(dtype=float)  # (N, J) [rad/s]
    joint_vel_prev: wp.array2d(dtype=float)  # (N, J) [rad/s], joint_acc_dt earlier
    joint_torque: wp.array2d(dtype=float)  # (N, J) [N m]
    actions: wp.array2d(dtype=float)  # (N, J) a_t
    actions_prev: wp.array2d(dtype=float)  # (N, J) a_{t-1}
    actions_prev2: wp.array2d(dtype=float)  # (N, J) a_{t-2}
    foot_pos_b: wp.array2d(dtype=wp.vec3)  # (N, F) [m]
    foot_vel_b: wp.array2d(dtype=wp.vec3)  # (N, F) [m/s]
    foot_contact: wp.array2d(dtype=wp.int32)  # (N, F) 1 touching the ground, else 0
    joint_acc_dt: float  # [s] between joint_vel_prev and joint_vel
    policy_dt: float  # [s] one policy step


INPUTS: tuple[str, ...] = tuple(RewardInputs.__annotations__)
"""The fields the env (and the reward computer's step constants) fill."""
STATE_DTYPES = {"float32": wp.float32, "int32": wp.int32}


def _add_table_fields(cls: type, terms: tuple[RewardTerm, ...]) -> type:
    """``cls`` with one float field per parameter of ``terms`` and one 2-D array per term state."""
    fields = cls.__annotations__
    for param in table_params(terms):
        fields[param.name] = float
    for term in terms:
        for state in term.state:
            fields[state.name] = wp.array2d(dtype=STATE_DTYPES[state.dtype])
    return cls


RewardInputs = wp.struct(_add_table_fields(RewardInputs, TERMS))


# ----------------------------------------------------------------------------- terms


@wp.func
def reward_power(s: RewardInputs, env: int) -> float:
    """Mechanical power magnitude sum_j |tau_j| |qdot_j| [W]."""
    total = float(0.0)
    for j in range(s.joint_torque.shape[1]):
        total += wp.abs(s.joint_torque[env, j]) * wp.abs(s.joint_vel[env, j])
    return total


@wp.func
def reward_tracking_lin_vel(s: RewardInputs, env: int) -> float:
    """exp(-||v_cmd_xy - v_xy||^2 / sigma), v in the body frame [-]."""
    command = s.commands[env]
    lin_vel_b = s.base_lin_vel_b[env]
    dx = command[0] - lin_vel_b[0]
    dy = command[1] - lin_vel_b[1]
    return wp.exp(-(dx * dx + dy * dy) / s.tracking_sigma)


@wp.func
def reward_tracking_ang_vel(s: RewardInputs, env: int) -> float:
    """exp(-(w_cmd_yaw - w_z)^2 / sigma) [-]."""
    dz = s.commands[env][2] - s.base_ang_vel_b[env][2]
    return wp.exp(-(dz * dz) / s.tracking_sigma)


@wp.func
def reward_lin_vel_z(s: RewardInputs, env: int) -> float:
    """v_z^2 [m^2/s^2]."""
    lin_vel_b = s.base_lin_vel_b[env]
    return lin_vel_b[2] * lin_vel_b[2]


@wp.func
def reward_ang_vel_xy(s: RewardInputs, env: int) -> float:
    """w_x^2 + w_y^2 [rad^2/s^2]."""
    ang_vel_b = s.base_ang_vel_b[env]
    return ang_vel_b[0] * ang_vel_b[0] + ang_vel_b[1] * ang_vel_b[1]


@wp.func
def reward_joint_acc(s: RewardInputs, env: int) -> float:
    """||(qdot - qdot_prev) / dt||^2 [rad^2/s^4]."""
    total = float(0.0)
    for j in range(s.joint_vel.shape[1]):
        acc = (s.joint_vel[env, j] - s.joint_vel_prev[env, j]) / s.joint_acc_dt
        total += acc * acc
    return total


@wp.func
def reward_base_height(s: RewardInputs, env: int) -> float:
    """(h_target - h)^2 with h above the local terrain [m^2]."""
    err = s.base_height_target - s.base_height[env]
    return err * err


@wp.func
def reward_joint_torques(s: RewardInputs, env: int) -> float:
    """||tau||^2 [N^2 m^2]."""
    total = float(0.0)
    for j in range(s.joint_torque.shape[1]):
        total += s.joint_torque[env, j] * s.joint_torque[env, j]
    return total


@wp.func
def reward_action_rate(s: RewardInputs, env: int) -> float:
    """||a_t - a_{t-1}||^2 [-]."""
    total = float(0.0)
    for j in range(s.actions.shape[1]):
        d = s.actions[env, j] - s.actions_prev[env, j]
        total += d * d
    return total


@wp.func
def reward_action_smoothness(s: RewardInputs, env: int) -> float:
    """||a_t - 2 a_{t-1} + a_{t-2}||^2 [-]."""
    total = float(0.0)
    for j in range(s.actions.shape[1]):
        d = s.actions[env, j] - 2.0 * s.actions_prev[env, j] + s.actions_prev2[env, j]
        total += d * d
    return total


@wp.func
def reward_foot_clearance(s: RewardInputs, env: int) -> float:
    """sum_i (p_z_target - p_z_i)^2 ||v_xy_i||, base frame [m^3/s]."""
    total = float(0.0)
    for i in range(s.foot_pos_b.shape[1]):
        err = s.foot_clearance_target - s.foot_pos_b[env, i][2]
        v = s.foot_vel_b[env, i]
        total += err * err * wp.sqrt(v[0] * v[0] + v[1] * v[1])
    return total


@wp.func
def reward_orientation(s: RewardInputs, env: int) -> float:
    """g_x^2 + g_y^2 of the gravity direction in the body frame [-]."""
    g = s.projected_gravity[env]
    return g[0] * g[0] + g[1] * g[1]


@wp.func
def reward_feet_air_time(s: RewardInputs, env: int) -> float:
    """legged_gym's feet air time: sum over the feet that touch down of (t_air - air_time_target)
    [s], t_air the time since the foot last touched (this step included); 0 while the planar
    command is no faster than ``air_time_min_command``.

    A foot touches down when it had air time and touches now or touched at the last step
    (legged_gym's filter of a contact lost for one step). Keeps each foot's air time [s] and
    last contact flag in ``s.air_time`` and ``s.last_foot_contact``.
    """
    total = float(0.0)
    for f in range(s.foot_contact.shape[1]):
        contact = s.foot_contact[env, f]
        touching = contact != 0 or s.last_foot_contact[env, f] != 0
        s.last_foot_contact[env, f] = contact
        before = s.air_time[env, f]
        air = before + s.policy_dt
        if touching:
            if before > 0.0:
                total += air - s.air_time_target
            air = 0.0
        s.air_time[env, f] = air
    command = s.commands[env]
    if wp.sqrt(command[0] * command[0] + command[1] * command[1]) <= s.air_time_min_command:
        total = 0.0
    return total


# ----------------------------------------------------------------------------- the table


def term_function(term: RewardTerm, functions: dict | None = None):
    """The ``@wp.func`` of a table row: ``functions[name]`` if given there, else ``reward_<name>``
    of this module."""
    func = (functions or {}).get(term.name) or globals().get(f"reward_{term.name}")
    if func is None:
        raise TypeError(f"reward term {term.name!r} has no function reward_{term.name} in kernels/rewards.py")
    return func


TERM_COUNT = len(TERMS)


def check_table(terms: tuple[RewardTerm, ...], functions: dict | None = None) -> None:
    """Raise TypeError where a row has no function, reads an input :class:`RewardInputs` lacks, has
    a parameter or state that is not one of its fields (the struct is built from ``TERMS``) or
    that another row declares otherwise, or repeats a name."""
    fields = set(RewardInputs.vars)
    declared: dict[str, tuple] = {}
    for term in terms:
        term_function(term, functions)
        unknown = set(term.reads) - set(INPUTS)
        if unknown:
            raise TypeError(f"reward term {term.name!r} reads {sorted(unknown)}, which RewardInputs lacks")
        for item in (*term.params, *term.state):
            if item.name not in fields or item.name in INPUTS:
                raise TypeError(f"reward term {term.name!r} declares {item.name!r}, which is no parameter or state "
                                "field of RewardInputs (built from the rows of TERMS)")
            if declared.setdefault(item.name, item) != item:
                raise TypeError(f"{item.name!r} is declared twice, differently: {declared[item.name]} and {item}")
    names = [t.name for t in terms]
    if len(set(names)) != len(names):
        raise TypeError(f"reward term names must be unique, got {names}")



# ----------------------------------------------------------------------------- kernels


def reward_kernel(terms: tuple[RewardTerm, ...], functions: dict | None = None, module: str | None = None):
    """The fused reward kernel of ``terms`` (their functions unrolled in table order; ``functions``
    names any that are not ``reward_<name>`` here); ``module`` as ``wp.kernel``'s (``"unique"``
    for a table built at run time, which then leaves this module's compiled code alone)."""
    check_table(terms, functions)
    funcs = tuple(term_function(t, functions) for t in terms)
    count = len(funcs)

    def compute_rewards(
        s: RewardInputs,
        weights: wp.array(dtype=float),
        dt_policy: float,
        only_positive_rewards: int,
        # outputs
        reward: wp.array(dtype=float),
        term_values: wp.array2d(dtype=float),
        episode_sums: wp.array2d(dtype=float),
    ):
        """One thread per env: every term (unrolled), its weighted dt-scaled value and the total;
        a term whose weight is 0 is not evaluated and writes 0. ``weights`` (K,), the buffers (N, K)."""
        env = wp.tid()
        for k in range(term_values.shape[1]):
            term_values[env, k] = 0.0
        for k in range(wp.static(count)):
            if weights[k] != 0.0:
                term_values[env, k] = wp.static(funcs[k])(s, env)

        # scale by weight * dt_policy, sum, accumulate
        total = float(0.0)
        for k in range(term_values.shape[1]):
            r = weights[k] * dt_policy * term_values[env, k]
            term_values[env, k] = r
            episode_sums[env, k] += r
            total += r
        if only_positive_rewards != 0:
            total = wp.max(total, 0.0)
        reward[env] = total

    return wp.kernel(compute_rewards, name="compute_rewards", module=module)


compute_rewards = reward_kernel(TERMS)
"""The fused kernel of :data:`TERMS`; launch (N,)."""


@wp.kernel
def drop_diverged_rewards_kernel(
    diverged: wp.array[wp.int32],
    # outputs
    reward: wp.array[float],
    term_values: wp.array2d[float],
    episode_sums: wp.array2d[float],
):
    """Zero the reward, terms and episode sums of diverged worlds; launch dim num_envs.

    Their state was not finite, so their reward may not be either: one exploding world must not
    turn the returns (and then the networks) into NaN.
    """
    env = wp.tid()
    if diverged[env] == 0:
        return
    reward[env] = 0.0
    for k in range(term_values.shape[1]):
        term_values[env, k] = 0.0
        episode_sums[env, k] = 0.0


@wp.kernel
def collect_and_reset_episode_sums(
    reset_mask: wp.array(dtype=Any),
    # outputs
    episode_sums: wp.array2d(dtype=float),
    term_totals: wp.array(dtype=float),
    reset_count: wp.array(dtype=wp.int32),
):
    """Launch (N, K): add the sums of masked envs to `term_totals`, count them, zero them."""
    env, k = wp.tid()
    if reset_mask[env]:
        wp.atomic_add(term_totals, k, episode_sums[env, k])
        episode_sums[env, k] = 0.0
        if k == 0:
            wp.atomic_add(reset_count, 0, 1)


for _mask_dtype in (wp.bool, wp.int32, wp.uint8):
    wp.overload(collect_and_reset_episode_sums, {"reset_mask": wp.array(dtype=_mask_dtype)})


@wp.kernel
def zero_term_state_kernel(
    done: wp.array(dtype=wp.int32),
    # outputs
    state: wp.array2d(dtype=Any),
):
    """Launch (N, C): zero a term's state (N, C) for the envs with ``done != 0`` (a new episode)."""
    env, k = wp.tid()
    if done[env] != 0:
        state[env, k] = state.dtype(0)


for _state_dtype in STATE_DTYPES.values():
    wp.overload(zero_term_state_kernel, {"state": wp.array2d(dtype=_state_dtype)})


@wp.kernel
def episode_term_means(
    term_totals: wp.array(dtype=float),
    reset_count: wp.array(dtype=wp.int32),
    episode_length_s: float,
    # outputs
    term_means: wp.array(dtype=float),
):
    """Launch (K,): mean episode sum over the reset envs per second of episode; 0 if none reset."""
    k = wp.tid()
    count = reset_count[0]
    mean = float(0.0)
    if count > 0:
        mean = term_totals[k] / (float(count) * episode_length_s)
    term_means[k] = mean

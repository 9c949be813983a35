"""Reward terms of the SLR task: one `@wp.func` per term, one fused kernel per step.

Each term function returns the raw (unweighted) value for one env. The fused
kernel `compute_rewards` multiplies it by `weight * dt_policy` (legged_gym
scales its reward weights by the policy dt), writes that into the per-term
buffer, adds it to the total and to the episode sums. Terms whose weight is 0
are not evaluated and write 0. Column order is `REWARD_TERMS`.

All velocities of the base are in the base (body) frame, as legged_gym uses
`base_lin_vel` / `base_ang_vel`; foot positions and velocities are relative to
the base and rotated into the base frame by the caller.
"""

from __future__ import annotations

from typing import Any

import warp as wp

from slr_warp.envs.reward_config import REWARD_TERMS, RewardConfig

# Column of each term in the (N, K) buffers, taken from REWARD_TERMS.
TERM_POWER = wp.constant(REWARD_TERMS.index("power"))
TERM_TRACKING_LIN_VEL = wp.constant(REWARD_TERMS.index("tracking_lin_vel"))
TERM_TRACKING_ANG_VEL = wp.constant(REWARD_TERMS.index("tracking_ang_vel"))
TERM_LIN_VEL_Z = wp.constant(REWARD_TERMS.index("lin_vel_z"))
TERM_ANG_VEL_XY = wp.constant(REWARD_TERMS.index("ang_vel_xy"))
TERM_JOINT_ACC = wp.constant(REWARD_TERMS.index("joint_acc"))
TERM_BASE_HEIGHT = wp.constant(REWARD_TERMS.index("base_height"))
TERM_JOINT_TORQUES = wp.constant(REWARD_TERMS.index("joint_torques"))
TERM_ACTION_RATE = wp.constant(REWARD_TERMS.index("action_rate"))
TERM_ACTION_SMOOTHNESS = wp.constant(REWARD_TERMS.index("action_smoothness"))
TERM_FOOT_CLEARANCE = wp.constant(REWARD_TERMS.index("foot_clearance"))
TERM_ORIENTATION = wp.constant(REWARD_TERMS.index("orientation"))
TERM_COUNT = len(REWARD_TERMS)


# ----------------------------------------------------------------------------- terms


@wp.func
def reward_power(joint_torque: wp.array2d(dtype=float), joint_vel: wp.array2d(dtype=float), env: int):
    """Mechanical power magnitude sum_j |tau_j| |qdot_j| [W]."""
    total = float(0.0)
    for j in range(joint_torque.shape[1]):
        total += wp.abs(joint_torque[env, j]) * wp.abs(joint_vel[env, j])
    return total


@wp.func
def reward_tracking_lin_vel(command: wp.vec3, lin_vel_b: wp.vec3, sigma: float):
    """exp(-||v_cmd_xy - v_xy||^2 / sigma), v in the body frame [-]."""
    dx = command[0] - lin_vel_b[0]
    dy = command[1] - lin_vel_b[1]
    return wp.exp(-(dx * dx + dy * dy) / sigma)


@wp.func
def reward_tracking_ang_vel(command: wp.vec3, ang_vel_b: wp.vec3, sigma: float):
    """exp(-(w_cmd_yaw - w_z)^2 / sigma) [-]."""
    dz = command[2] - ang_vel_b[2]
    return wp.exp(-(dz * dz) / sigma)


@wp.func
def reward_lin_vel_z(lin_vel_b: wp.vec3):
    """v_z^2 [m^2/s^2]."""
    return lin_vel_b[2] * lin_vel_b[2]


@wp.func
def reward_ang_vel_xy(ang_vel_b: wp.vec3):
    """w_x^2 + w_y^2 [rad^2/s^2]."""
    return ang_vel_b[0] * ang_vel_b[0] + ang_vel_b[1] * ang_vel_b[1]


@wp.func
def reward_joint_acc(
    joint_vel: wp.array2d(dtype=float), joint_vel_prev: wp.array2d(dtype=float), dt: float, env: int
):
    """||(qdot - qdot_prev) / dt||^2 [rad^2/s^4]."""
    total = float(0.0)
    for j in range(joint_vel.shape[1]):
        acc = (joint_vel[env, j] - joint_vel_prev[env, j]) / dt
        total += acc * acc
    return total


@wp.func
def reward_base_height(base_height: float, target: float):
    """(h_target - h)^2 with h above the local terrain [m^2]."""
    err = target - base_height
    return err * err


@wp.func
def reward_joint_torques(joint_torque: wp.array2d(dtype=float), env: int):
    """||tau||^2 [N^2 m^2]."""
    total = float(0.0)
    for j in range(joint_torque.shape[1]):
        total += joint_torque[env, j] * joint_torque[env, j]
    return total


@wp.func
def reward_action_rate(actions: wp.array2d(dtype=float), actions_prev: wp.array2d(dtype=float), env: int):
    """||a_t - a_{t-1}||^2 [-]."""
    total = float(0.0)
    for j in range(actions.shape[1]):
        d = actions[env, j] - actions_prev[env, j]
        total += d * d
    return total


@wp.func
def reward_action_smoothness(
    actions: wp.array2d(dtype=float),
    actions_prev: wp.array2d(dtype=float),
    actions_prev2: wp.array2d(dtype=float),
    env: int,
):
    """||a_t - 2 a_{t-1} + a_{t-2}||^2 [-]."""
    total = float(0.0)
    for j in range(actions.shape[1]):
        d = actions[env, j] - 2.0 * actions_prev[env, j] + actions_prev2[env, j]
        total += d * d
    return total


@wp.func
def reward_foot_clearance(
    foot_pos_b: wp.array2d(dtype=wp.vec3), foot_vel_b: wp.array2d(dtype=wp.vec3), target_z: float, env: int
):
    """sum_i (p_z_target - p_z_i)^2 ||v_xy_i||, base frame [m^3/s]."""
    total = float(0.0)
    for i in range(foot_pos_b.shape[1]):
        err = target_z - foot_pos_b[env, i][2]
        v = foot_vel_b[env, i]
        total += err * err * wp.sqrt(v[0] * v[0] + v[1] * v[1])
    return total


@wp.func
def reward_orientation(projected_gravity: wp.vec3):
    """g_x^2 + g_y^2 of the gravity direction in the body frame [-]."""
    return projected_gravity[0] * projected_gravity[0] + projected_gravity[1] * projected_gravity[1]


# ----------------------------------------------------------------------------- kernels


@wp.kernel
def compute_rewards(
    base_lin_vel_b: wp.array(dtype=wp.vec3),
    base_ang_vel_b: wp.array(dtype=wp.vec3),
    projected_gravity: wp.array(dtype=wp.vec3),
    commands: wp.array(dtype=wp.vec3),
    base_height: wp.array(dtype=float),
    joint_vel: wp.array2d(dtype=float),
    joint_vel_prev: wp.array2d(dtype=float),
    joint_torque: wp.array2d(dtype=float),
    actions: wp.array2d(dtype=float),
    actions_prev: wp.array2d(dtype=float),
    actions_prev2: wp.array2d(dtype=float),
    foot_pos_b: wp.array2d(dtype=wp.vec3),
    foot_vel_b: wp.array2d(dtype=wp.vec3),
    weights: wp.array(dtype=float),
    dt_policy: float,
    joint_acc_dt: float,
    tracking_sigma: float,
    base_height_target: float,
    foot_clearance_target: float,
    only_positive_rewards: int,
    # outputs
    reward: wp.array(dtype=float),
    term_values: wp.array2d(dtype=float),
    episode_sums: wp.array2d(dtype=float),
):
    """One thread per env: all terms, their weighted dt-scaled values and the total."""
    env = wp.tid()
    lin_vel = base_lin_vel_b[env]
    ang_vel = base_ang_vel_b[env]
    cmd = commands[env]
    for k in range(term_values.shape[1]):
        term_values[env, k] = 0.0

    # raw values of the enabled terms; a zero-weight term is not evaluated and stays 0
    if weights[TERM_POWER] != 0.0:
        term_values[env, TERM_POWER] = reward_power(joint_torque, joint_vel, env)
    if weights[TERM_TRACKING_LIN_VEL] != 0.0:
        term_values[env, TERM_TRACKING_LIN_VEL] = reward_tracking_lin_vel(cmd, lin_vel, tracking_sigma)
    if weights[TERM_TRACKING_ANG_VEL] != 0.0:
        term_values[env, TERM_TRACKING_ANG_VEL] = reward_tracking_ang_vel(cmd, ang_vel, tracking_sigma)
    if weights[TERM_LIN_VEL_Z] != 0.0:
        term_values[env, TERM_LIN_VEL_Z] = reward_lin_vel_z(lin_vel)
    if weights[TERM_ANG_VEL_XY] != 0.0:
        term_values[env, TERM_ANG_VEL_XY] = reward_ang_vel_xy(ang_vel)
    if weights[TERM_JOINT_ACC] != 0.0:
        term_values[env, TERM_JOINT_ACC] = reward_joint_acc(joint_vel, joint_vel_prev, joint_acc_dt, env)
    if weights[TERM_BASE_HEIGHT] != 0.0:
        term_values[env, TERM_BASE_HEIGHT] = reward_base_height(base_height[env], base_height_target)
    if weights[TERM_JOINT_TORQUES] != 0.0:
        term_values[env, TERM_JOINT_TORQUES] = reward_joint_torques(joint_torque, env)
    if weights[TERM_ACTION_RATE] != 0.0:
        term_values[env, TERM_ACTION_RATE] = reward_action_rate(actions, actions_prev, env)
    if weights[TERM_ACTION_SMOOTHNESS] != 0.0:
        term_values[env, TERM_ACTION_SMOOTHNESS] = reward_action_smoothness(
            actions, actions_prev, actions_prev2, env
        )
    if weights[TERM_FOOT_CLEARANCE] != 0.0:
        term_values[env, TERM_FOOT_CLEARANCE] = reward_foot_clearance(
            foot_pos_b, foot_vel_b, foot_clearance_target, env
        )
    if weights[TERM_ORIENTATION] != 0.0:
        term_values[env, TERM_ORIENTATION] = reward_orientation(projected_gravity[env])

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


# ----------------------------------------------------------------------------- class


class RewardComputer:
    """Preallocated reward buffers and one fused launch per policy step.

    Outputs (Warp arrays on `device`, allocated once; wrap with `wp.to_torch`):
        reward             (N,)   float32  total reward of the step (clipped at 0 if configured)
        term_values        (N, K) float32  weight * dt_policy * raw term, columns in REWARD_TERMS order
        episode_sums       (N, K) float32  running sum of term_values since the env's last reset
        episode_term_means (K,)   float32  written by reset_episode_sums(): mean episode sum of the
                                           reset envs divided by the episode length [1/s]
        reset_count        (1,)   int32    number of envs in the last reset_episode_sums() mask
        term_totals        (K,)   float32  their summed episode sums per term
    """

    term_names = REWARD_TERMS

    def __init__(self, config: RewardConfig, num_envs: int, device: wp.DeviceLike = None):
        if config.tracking_sigma <= 0.0:
            raise ValueError(f"tracking_sigma must be > 0, got {config.tracking_sigma}")
        self.config = config
        self.num_envs = int(num_envs)
        self.device = wp.get_device(device)
        k = len(REWARD_TERMS)
        self.weights = wp.array(config.weights(), dtype=float, device=self.device)
        self.reward = wp.zeros(self.num_envs, dtype=float, device=self.device)
        self.term_values = wp.zeros((self.num_envs, k), dtype=float, device=self.device)
        self.episode_sums = wp.zeros((self.num_envs, k), dtype=float, device=self.device)
        self.episode_term_means = wp.zeros(k, dtype=float, device=self.device)
        self.reset_count = wp.zeros(1, dtype=wp.int32, device=self.device)
        self.term_totals = wp.zeros(k, dtype=float, device=self.device)

    def set_weights(self, config: RewardConfig) -> None:
        """Copy new weights (e.g. a curriculum) into the device buffer without reallocating."""
        self.config = config
        self.weights.assign(config.weights())

    def compute(
        self,
        *,
        base_lin_vel_b: wp.array,
        base_ang_vel_b: wp.array,
        projected_gravity: wp.array,
        commands: wp.array,
        base_height: wp.array,
        joint_vel: wp.array,
        joint_vel_prev: wp.array,
        joint_torque: wp.array,
        actions: wp.array,
        actions_prev: wp.array,
        actions_prev2: wp.array,
        foot_pos_b: wp.array,
        foot_vel_b: wp.array,
        dt_policy: float,
        joint_acc_dt: float | None = None,
    ) -> wp.array:
        """Evaluate all terms for every env; returns `self.reward`.

        Args (N envs, J joints, F feet; body frame = base frame):
            base_lin_vel_b (N,) vec3 [m/s]; base_ang_vel_b (N,) vec3 [rad/s];
            projected_gravity (N,) vec3 unit gravity direction in the body frame;
            commands (N,) vec3 (vx [m/s], vy [m/s], yaw rate [rad/s]);
            base_height (N,) float [m] above the local terrain;
            joint_vel, joint_vel_prev (N, J) float [rad/s]; joint_torque (N, J) float [N m];
            actions, actions_prev, actions_prev2 (N, J) float (a_t, a_{t-1}, a_{t-2});
            foot_pos_b (N, F) vec3 [m] and foot_vel_b (N, F) vec3 [m/s], relative to the base
            and rotated into the base frame;
            dt_policy: policy step [s], multiplies every weight;
            joint_acc_dt: step [s] between joint_vel_prev and joint_vel (default dt_policy).
        """
        n = self.num_envs
        vec_n = {"base_lin_vel_b": base_lin_vel_b, "base_ang_vel_b": base_ang_vel_b,
                 "projected_gravity": projected_gravity, "commands": commands}  # fmt: skip
        for name, arr in vec_n.items():
            _check(name, arr, wp.vec3, (n,))
        _check("base_height", base_height, wp.float32, (n,))
        joint_shape = (n, joint_vel.shape[1] if joint_vel.ndim == 2 else -1)
        joints = {"joint_vel": joint_vel, "joint_vel_prev": joint_vel_prev, "joint_torque": joint_torque,
                  "actions": actions, "actions_prev": actions_prev, "actions_prev2": actions_prev2}  # fmt: skip
        for name, arr in joints.items():
            _check(name, arr, wp.float32, joint_shape)
        foot_shape = (n, foot_pos_b.shape[1] if foot_pos_b.ndim == 2 else -1)
        _check("foot_pos_b", foot_pos_b, wp.vec3, foot_shape)
        _check("foot_vel_b", foot_vel_b, wp.vec3, foot_shape)
        if joint_acc_dt is None:
            joint_acc_dt = dt_policy
        if joint_acc_dt <= 0.0:
            raise ValueError(f"joint_acc_dt must be > 0, got {joint_acc_dt}")
        cfg = self.config
        wp.launch(
            compute_rewards,
            dim=n,
            inputs=[
                base_lin_vel_b, base_ang_vel_b, projected_gravity, commands, base_height,
                joint_vel, joint_vel_prev, joint_torque, actions, actions_prev, actions_prev2,
                foot_pos_b, foot_vel_b, self.weights, float(dt_policy), float(joint_acc_dt),
                float(cfg.tracking_sigma), float(cfg.base_height_target),
                float(cfg.foot_clearance_target), int(bool(cfg.only_positive_rewards)),
            ],  # fmt: skip
            outputs=[self.reward, self.term_values, self.episode_sums],
            device=self.device,
        )
        return self.reward

    def reset_episode_sums(self, reset_mask: wp.array, episode_length_s: float) -> wp.array:
        """Write per-term episode means of the masked envs, then zero their episode sums.

        reset_mask: (N,) bool, int32 or uint8; non-zero marks an env being reset.
        episode_length_s: episode length [s] to divide by (legged_gym divides by the
        maximum episode length, `max_episode_length_s`, when it logs `rew_<name>`).
        Returns `self.episode_term_means` (K,), 0 for every term if no env was masked.
        Everything stays on the device: no host synchronisation.
        """
        if reset_mask.ndim != 1 or reset_mask.shape[0] != self.num_envs:
            raise ValueError(f"reset_mask must have shape ({self.num_envs},), got {reset_mask.shape}")
        if episode_length_s <= 0.0:
            raise ValueError(f"episode_length_s must be > 0, got {episode_length_s}")
        self.term_totals.zero_()
        self.reset_count.zero_()
        wp.launch(
            collect_and_reset_episode_sums,
            dim=(self.num_envs, len(REWARD_TERMS)),
            inputs=[reset_mask],
            outputs=[self.episode_sums, self.term_totals, self.reset_count],
            device=self.device,
        )
        wp.launch(
            episode_term_means,
            dim=len(REWARD_TERMS),
            inputs=[self.term_totals, self.reset_count, float(episode_length_s)],
            outputs=[self.episode_term_means],
            device=self.device,
        )
        return self.episode_term_means

    def episode_term_means_dict(self) -> dict[str, float]:
        """Host copy of `episode_term_means` keyed `rew_<name>` (synchronises; for the logger)."""
        values = self.episode_term_means.numpy()
        return {f"rew_{name}": float(v) for name, v in zip(REWARD_TERMS, values)}


def _check(name: str, arr: wp.array, dtype: type, shape: tuple[int, ...]) -> None:
    if not isinstance(arr, wp.array):
        raise TypeError(f"{name} must be a wp.array, got {type(arr).__name__}")
    if arr.dtype != dtype:
        raise TypeError(f"{name} must have dtype {dtype.__name__}, got {arr.dtype.__name__}")
    if tuple(arr.shape) != tuple(shape) or -1 in shape:
        raise ValueError(f"{name} must have shape {shape}, got {tuple(arr.shape)}")


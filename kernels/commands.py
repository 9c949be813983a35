"""Velocity commands: per-env resampling on a timer and the heading controller.

A command is (vx [m/s], vy [m/s], yaw rate [rad/s]) in the base frame. It is resampled when an
env's episode step is a multiple of the resample interval (step 0 included, so every reset draws a
new command); an interval of 0 never resamples (commands set from outside). In heading mode a target heading is drawn instead of a yaw rate, and the yaw-rate
command tracks it each step: ``clip(gain * wrap(heading - yaw), -limit, limit)``.

The planar ranges live in a device array, so that the command curriculum can widen them inside
the captured step: once per episode length, when the envs that finished since the last check
tracked the linear velocity well enough, each bound moves out by one step, up to its limit.
"""

from __future__ import annotations

import warp as wp

from .random_streams import SITE_COMMANDS, stream_seed


@wp.func
def wrap_to_pi(angle: float) -> float:
    """Angle wrapped into [-pi, pi)."""
    return angle - 2.0 * wp.pi * wp.floor((angle + wp.pi) / (2.0 * wp.pi))


@wp.func
def yaw_of(q: wp.quat) -> float:
    """Yaw angle [rad] of the body x axis projected on the world xy plane."""
    fwd = wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))
    return wp.atan2(fwd[1], fwd[0])


@wp.kernel
def command_kernel(
    base_quat: wp.array[wp.quat],
    episode_step: wp.array[wp.int32],
    resample_interval: int,
    lin_vel_ranges: wp.array[wp.vec2],
    ang_vel_yaw: wp.vec2,
    heading_range: wp.vec2,
    heading_mode: int,
    heading_gain: float,
    yaw_rate_limit: float,
    min_lin_vel_norm: float,
    seed: int,
    step_counter: wp.array[int],
    env_mask: wp.array[wp.int32],
    only_masked: int,
    # outputs
    commands: wp.array[wp.vec3],
    heading_target: wp.array[float],
):
    """Resample due commands and update the heading-mode yaw rate; launch dim num_envs.

    ``lin_vel_ranges`` (2,): the (min, max) of vx and of vy [m/s]. With ``only_masked`` set, envs
    with ``env_mask[env] == 0`` are left untouched.
    """
    env = wp.tid()
    if only_masked != 0 and env_mask[env] == 0:
        return
    cmd = commands[env]
    if resample_interval > 0 and episode_step[env] % resample_interval == 0:
        rng = wp.rand_init(stream_seed(seed, step_counter[0], SITE_COMMANDS), env)
        x_range = lin_vel_ranges[0]
        y_range = lin_vel_ranges[1]
        vx = wp.randf(rng, x_range[0], x_range[1])
        vy = wp.randf(rng, y_range[0], y_range[1])
        wz = wp.randf(rng, ang_vel_yaw[0], ang_vel_yaw[1])
        heading_target[env] = wp.randf(rng, heading_range[0], heading_range[1])
        if wp.sqrt(vx * vx + vy * vy) < min_lin_vel_norm:
            vx = 0.0
            vy = 0.0
        cmd = wp.vec3(vx, vy, wz)
    if heading_mode != 0:
        err = wrap_to_pi(heading_target[env] - yaw_of(base_quat[env]))
        cmd = wp.vec3(cmd[0], cmd[1], wp.clamp(heading_gain * err, -yaw_rate_limit, yaw_rate_limit))
    commands[env] = cmd


@wp.kernel
def command_curriculum_kernel(
    term_totals: wp.array[float],
    reset_count: wp.array[wp.int32],
    step_counter: wp.array[int],
    interval: int,
    term_index: int,
    episode_length_s: float,
    threshold: float,
    step: float,
    max_lin_vel_x: wp.vec2,
    max_lin_vel_y: wp.vec2,
    # outputs
    tally: wp.array[float],
    lin_vel_ranges: wp.array[wp.vec2],
):
    """Widen the planar command ranges when tracking is good; launch dim 1, every step.

    ``term_totals[term_index]`` is the summed episode reward of term ``term_index`` over the
    ``reset_count[0]`` envs that finished this step; ``tally`` (2,) adds them up (sum, count).
    On the steps where ``step_counter[0] + 1`` is a multiple of ``interval``, if some env finished
    since the last check and their mean episode sum per second of episode
    (``sum / (count * episode_length_s)``) exceeds ``threshold``, the bounds of vx and vy move out
    by ``step`` [m/s], clamped to ``max_lin_vel_x`` / ``max_lin_vel_y`` (min <= 0 <= max); the
    tally then starts again.
    """
    total = tally[0] + term_totals[term_index]
    count = tally[1] + float(reset_count[0])
    if (step_counter[0] + 1) % interval != 0:
        tally[0] = total
        tally[1] = count
        return
    tally[0] = 0.0
    tally[1] = 0.0
    if count == 0.0 or total / (count * episode_length_s) <= threshold:
        return
    x = lin_vel_ranges[0]
    y = lin_vel_ranges[1]
    lin_vel_ranges[0] = wp.vec2(wp.clamp(x[0] - step, max_lin_vel_x[0], 0.0), wp.clamp(x[1] + step, 0.0, max_lin_vel_x[1]))
    lin_vel_ranges[1] = wp.vec2(wp.clamp(y[0] - step, max_lin_vel_y[0], 0.0), wp.clamp(y[1] + step, 0.0, max_lin_vel_y[1]))

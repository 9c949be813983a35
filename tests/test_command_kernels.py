"""Command resampling and the heading controller against hand-worked numbers."""

import math

import numpy as np
import pytest
import warp as wp

from slr_warp.kernels import commands as cmd_k

N = 256


def launch(quat, step, commands, heading, heading_mode=0, counter=0, seed=5, min_norm=0.0, mask=None, only=0,
           interval=500, heading_range=(-math.pi, math.pi)):
    mask = np.ones(len(step), np.int32) if mask is None else mask
    wp.launch(
        cmd_k.command_kernel, dim=len(step),
        inputs=[
            wp.array(quat, dtype=wp.quat), wp.array(step, dtype=wp.int32), interval,
            wp.array([wp.vec2(-1.0, 1.0), wp.vec2(-0.5, 0.25)], dtype=wp.vec2), wp.vec2(-2.0, 2.0),
            wp.vec2(*heading_range),
            heading_mode, 0.5, 1.0, min_norm, seed, wp.array([counter], dtype=int),
            wp.array(mask, dtype=wp.int32), only,
        ],
        outputs=[commands, heading], device="cpu",
    )
    return commands.numpy().copy(), heading.numpy().copy()


def identity(n):
    q = np.zeros((n, 4), np.float32)
    q[:, 3] = 1
    return q


def test_resample_in_ranges_and_covering_them():
    commands = wp.zeros(N, dtype=wp.vec3, device="cpu")
    heading = wp.zeros(N, dtype=float, device="cpu")
    # a heading range unlike the yaw-rate range (-2, 2), so that drawing one from the other shows
    cmd, head = launch(identity(N), np.zeros(N, np.int32), commands, heading, heading_range=(0.5, 1.5))
    for k, (lo, hi) in enumerate([(-1, 1), (-0.5, 0.25), (-2, 2)]):
        assert cmd[:, k].min() >= lo and cmd[:, k].max() <= hi
        assert cmd[:, k].min() < lo + 0.1 * (hi - lo) and cmd[:, k].max() > hi - 0.1 * (hi - lo)
    assert head.min() >= 0.5 and head.max() <= 1.5
    assert head.min() < 0.6 and head.max() > 1.4


def test_only_due_envs_resample():
    commands = wp.array(np.full((4, 3), 9.0, np.float32), dtype=wp.vec3, device="cpu")
    heading = wp.zeros(4, dtype=float, device="cpu")
    cmd, _ = launch(identity(4), np.array([0, 1, 500, 499], np.int32), commands, heading)
    for env in (0, 2):  # due at steps 0 and 500 (interval 500): a fresh draw in the ranges
        assert -1.0 <= cmd[env, 0] <= 1.0 and -0.5 <= cmd[env, 1] <= 0.25 and -2.0 <= cmd[env, 2] <= 2.0
    np.testing.assert_array_equal(cmd[1], 9.0)
    np.testing.assert_array_equal(cmd[3], 9.0)


def test_seed_and_counter_make_draws_reproducible():
    c1, _ = launch(identity(N), np.zeros(N, np.int32), wp.zeros(N, dtype=wp.vec3), wp.zeros(N, dtype=float))
    c2, _ = launch(identity(N), np.zeros(N, np.int32), wp.zeros(N, dtype=wp.vec3), wp.zeros(N, dtype=float))
    c3, _ = launch(identity(N), np.zeros(N, np.int32), wp.zeros(N, dtype=wp.vec3), wp.zeros(N, dtype=float),
                   counter=1)
    np.testing.assert_array_equal(c1, c2)
    assert not np.allclose(c1, c3)


def test_small_planar_commands_are_zeroed():
    cmd, _ = launch(identity(N), np.zeros(N, np.int32), wp.zeros(N, dtype=wp.vec3), wp.zeros(N, dtype=float),
                    min_norm=0.5)
    norm = np.linalg.norm(cmd[:, :2], axis=1)
    assert np.all((norm == 0) | (norm >= 0.5))
    assert (norm == 0).any() and (norm > 0).any()


def test_heading_controller():
    # Base yawed by +30 deg, target heading +90 deg: error 60 deg = 1.0472 rad -> 0.5 * err = 0.5236.
    # Target -170 deg seen from +170 deg: wrapped error +20 deg -> +0.1745.
    # Target +180 deg from 0: error pi -> clipped at 1.0.
    yaws = [math.radians(30), math.radians(170), 0.0]
    targets = [math.radians(90), math.radians(-170), math.pi - 1e-4]
    quat = np.array([[0, 0, math.sin(y / 2), math.cos(y / 2)] for y in yaws], np.float32)
    commands = wp.zeros(3, dtype=wp.vec3, device="cpu")
    heading = wp.array(np.array(targets, np.float32), device="cpu")
    cmd, head = launch(quat, np.ones(3, np.int32), commands, heading, heading_mode=1)
    np.testing.assert_allclose(cmd[:, 2], [0.5 * math.radians(60), 0.5 * math.radians(20), 1.0], atol=1e-4)
    np.testing.assert_allclose(head, targets, atol=1e-6)


def test_only_masked_envs_are_touched():
    commands = wp.array(np.full((4, 3), 9.0, np.float32), dtype=wp.vec3, device="cpu")
    heading = wp.zeros(4, dtype=float, device="cpu")
    cmd, head = launch(identity(4), np.zeros(4, np.int32), commands, heading, heading_mode=1,
                       mask=np.array([0, 1, 0, 0], np.int32), only=1)
    np.testing.assert_array_equal(cmd[[0, 2, 3]], 9.0)
    # the masked env got a fresh draw in its ranges, and its yaw rate steers to its heading: the
    # robot faces yaw 0, so the rate is clip(0.5 * heading, -1, 1)
    assert -1.0 <= cmd[1, 0] <= 1.0 and -0.5 <= cmd[1, 1] <= 0.25
    assert cmd[1, 2] == pytest.approx(np.clip(0.5 * head[1], -1.0, 1.0), abs=1e-6)
    np.testing.assert_array_equal(head[[0, 2, 3]], 0.0)


def curriculum(ranges, totals, count, counter, tally=(0.0, 0.0), interval=1000, index=1, length_s=20.0,
               threshold=0.8, step=0.1, max_x=(-1.0, 1.5), max_y=(-1.0, 1.0)):
    """Run the curriculum kernel once on (2, 2) ``ranges``; returns (new ranges, new tally)."""
    out = wp.array(np.asarray(ranges, np.float32), dtype=wp.vec2, device="cpu")
    tally = wp.array(np.asarray(tally, np.float32), dtype=float, device="cpu")
    wp.launch(
        cmd_k.command_curriculum_kernel, dim=1,
        inputs=[
            wp.array(np.asarray(totals, np.float32), dtype=float), wp.array([count], dtype=wp.int32),
            wp.array([counter], dtype=int), interval, index, length_s, threshold, step, wp.vec2(*max_x),
            wp.vec2(*max_y),
        ],
        outputs=[tally, out], device="cpu",
    )
    return out.numpy(), tally.numpy()


START = [[-0.5, 0.5], [-0.5, 0.5]]
WIDER = [[-0.6, 0.6], [-0.6, 0.6]]


def test_curriculum_widens_every_bound_by_one_step_when_tracking_is_good():
    # 3 episodes of 20 s summing 3 * 16.2 of term 1: 0.81 per second of episode > 0.8
    got, tally = curriculum(START, [0.0, 3 * 16.2, 0.0], count=3, counter=999)
    np.testing.assert_allclose(got, WIDER, atol=1e-6)
    np.testing.assert_array_equal(tally, [0.0, 0.0])  # a check starts the tally again


def test_curriculum_tallies_between_checks_and_judges_the_whole_interval():
    # not a check step: the finished episodes are added up, the ranges stay
    got, tally = curriculum(START, [5.0, 2 * 17.0, 5.0], count=2, counter=500, tally=(10.0, 1.0))
    np.testing.assert_array_equal(got, START)
    np.testing.assert_allclose(tally, [44.0, 3.0])
    # check step: two of the three episodes (17 / 20 = 0.85) would pass alone, but the first (10 / 20 = 0.5)
    # pulls the mean to 44 / (3 * 20) = 0.73 <= 0.8
    got, tally = curriculum(START, [0.0, 0.0, 0.0], count=0, counter=999, tally=(44.0, 3.0))
    np.testing.assert_array_equal(got, START)
    np.testing.assert_array_equal(tally, [0.0, 0.0])
    # nobody finished since the last check: nothing to judge
    got, _ = curriculum(START, [0.0, 0.0, 0.0], count=0, counter=1999)
    np.testing.assert_array_equal(got, START)
    # exactly at the threshold is not enough; other terms do not count
    got, _ = curriculum(START, [99.0, 16.0, 99.0], count=1, counter=1999)
    np.testing.assert_array_equal(got, START)
    got, _ = curriculum(START, [0.0, 17.0, 0.0], count=1, counter=2999)
    np.testing.assert_allclose(got, WIDER, atol=1e-6)


def test_curriculum_stops_at_each_limit():
    got, _ = curriculum([[-0.95, 1.45], [-1.0, 0.2]], [0.0, 20.0, 0.0], count=1, counter=999)
    np.testing.assert_allclose(got, [[-1.0, 1.5], [-1.0, 0.3]], atol=1e-6)

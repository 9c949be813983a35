"""The command curriculum inside the env step: when it widens the ranges, and what it samples."""

import dataclasses

import numpy as np
import pytest
import torch

from slr_warp.envs.config import go2_env, go2_eval_env, no_randomization, validate
from slr_warp.envs.go2_env import Go2Env


def make_env(threshold, num_envs=4):
    cfg = go2_env(num_envs=num_envs, seed=3)
    cfg = dataclasses.replace(
        cfg, episode_length_s=0.2, randomization=no_randomization(),  # 10 policy steps per episode
        commands=dataclasses.replace(cfg.commands, curriculum_threshold=threshold),
    )
    return Go2Env(cfg, device="cpu")


def run(env, steps):
    """Ranges (steps + 1, 2, 2) before and after every step, step counters before each step."""
    ranges, counters = [env.command_generator.curriculum.ranges.numpy().copy()], []
    for _ in range(steps):
        counters.append(int(env.step_counter.numpy()[0]))
        env.step(torch.zeros(env.num_envs, 12))
        ranges.append(env.command_generator.curriculum.ranges.numpy().copy())
        lo_hi = ranges[-1]
        cmd = env.commands_t.numpy()
        assert np.all(cmd[:, 0] >= lo_hi[0, 0] - 1e-6) and np.all(cmd[:, 0] <= lo_hi[0, 1] + 1e-6)
        assert np.all(cmd[:, 1] >= lo_hi[1, 0] - 1e-6) and np.all(cmd[:, 1] <= lo_hi[1, 1] + 1e-6)
    return np.array(ranges), counters


def test_ranges_widen_by_one_step_once_per_episode_length_when_tracking_passes():
    env = make_env(threshold=1e-4)  # any episode with some tracking reward passes
    np.testing.assert_allclose(env.command_generator.curriculum.ranges.numpy(), [[-0.5, 0.5], [-0.5, 0.5]])
    ranges, counters = run(env, 32)
    changed = [i for i in range(32) if not np.array_equal(ranges[i + 1], ranges[i])]
    assert changed, "the ranges never widened"
    for i in changed:
        assert (counters[i] + 1) % 10 == 0  # only on check steps
        np.testing.assert_allclose(ranges[i + 1] - ranges[i], [[-0.1, 0.1], [-0.1, 0.1]], atol=1e-6)
    # episodes time out at steps 9, 19, 29; the checks fall on steps 8, 18, 28: the first has no
    # finished episode to judge, the others judge the episodes that ended at 9 and at 19
    assert [counters[i] for i in changed] == [counters[0] + 18, counters[0] + 28]
    assert env.max_command_x() == pytest.approx(0.7)
    np.testing.assert_allclose(env.state_dict()["command_ranges"].numpy(), ranges[-1])


def test_ranges_stay_when_tracking_falls_short_or_the_curriculum_is_off():
    ranges, _ = run(make_env(threshold=1.0), 21)  # the tracking reward cannot reach its maximum
    np.testing.assert_allclose(ranges[-1], [[-0.5, 0.5], [-0.5, 0.5]])
    env = Go2Env(go2_eval_env(make_env(threshold=1e-4).cfg), device="cpu")
    assert not env.cfg.commands.curriculum and env.max_command_x() is None
    ranges, _ = run(env, 21)
    np.testing.assert_allclose(ranges[-1], [[-0.5, 0.5], [-0.5, 0.5]])


def test_limits_that_exclude_the_start_are_rejected():
    cfg = go2_env(num_envs=1)
    bad = dataclasses.replace(cfg, commands=dataclasses.replace(cfg.commands, curriculum_max_lin_vel_x=(-1.0, 0.4)))
    with pytest.raises(ValueError, match="curriculum_max_lin_vel_x"):
        validate(bad)
    bad = dataclasses.replace(cfg, commands=dataclasses.replace(cfg.commands, curriculum_step=0.0))
    with pytest.raises(ValueError, match="curriculum_step"):
        validate(bad)
    off = dataclasses.replace(cfg, commands=dataclasses.replace(cfg.commands, curriculum=False,
                                                                curriculum_max_lin_vel_x=(-1.0, 0.4)))
    validate(off)

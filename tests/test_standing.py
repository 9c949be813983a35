"""Physical invariant: a Go2 given a zero action (the default pose under PD) stays up on flat ground.

Guards against contact parameters that make resting contacts ring. With restitution mapped so
that e -> 1 meant an almost undamped contact, half the robots fell within a second.
"""

import numpy as np
import torch

from slr_warp.envs.factory import make_env
from slr_warp.runners.config import train_config


def test_most_robots_stand_for_a_second_with_zero_action_under_default_randomization():
    cfg = train_config("slr", num_envs=32, terrain="plane")  # paper-default randomisation, all parts on
    env = make_env(cfg, "cpu")
    fell = np.zeros(cfg.env.num_envs, dtype=bool)
    zeros = torch.zeros(cfg.env.num_envs, env.num_actions)
    for _ in range(50):  # 1 s at 50 Hz, landing from the spawn height included
        env.step(zeros)
        fell |= env.episodes.terminated.numpy() > 0
    # some fall legitimately (Kp and motor strength drawn at 0.8x with a 3 kg payload sag onto the trunk)
    assert fell.mean() < 0.2, f"{fell.mean():.0%} of the robots fell within 1 s with a zero action"
    assert env.diverged_worlds() == 0

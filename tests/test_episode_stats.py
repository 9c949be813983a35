"""EpisodeStats against episode totals worked out by hand."""

import pytest
import torch

from slr_warp.runners.episode_stats import EpisodeStats


def test_returns_lengths_terms_and_end_reasons_by_hand():
    stats = EpisodeStats(3, ("a", "b"), "cpu", end_reasons=("time_out", "fall"))
    no_terms = (torch.zeros(2), torch.zeros((), dtype=torch.int32))
    false = torch.zeros(3, dtype=torch.bool)
    # step 1: nothing ends
    stats.update(torch.tensor([1.0, 2.0, 3.0]), false, *no_terms, {"time_out": false, "fall": false})
    # step 2: env 0 falls (return 1 + 0.5, length 2); its terms a = 4, b = -1
    stats.update(torch.tensor([0.5, 1.0, 1.0]), torch.tensor([True, False, False]),
                 torch.tensor([4.0, -1.0]), torch.tensor(1, dtype=torch.int32),
                 {"time_out": false, "fall": torch.tensor([True, False, False])})
    # step 3: envs 0 (new episode, return 2, length 1) and 2 (return 3 + 1 + 1, length 3) time out;
    # their mean terms a = 1, b = 0
    stats.update(torch.tensor([2.0, 1.0, 1.0]), torch.tensor([True, False, True]),
                 torch.tensor([1.0, 0.0]), torch.tensor(2, dtype=torch.int32),
                 {"time_out": torch.tensor([True, False, True]), "fall": false})
    out = stats.summary()
    assert out["episode/reward"] == pytest.approx((1.5 + 2.0 + 5.0) / 3)
    assert out["episode/length"] == pytest.approx((2 + 1 + 3) / 3)
    assert out["episode/rew_a"] == pytest.approx((4.0 + 2 * 1.0) / 3)
    assert out["episode/rew_b"] == pytest.approx(-1.0 / 3)
    assert out["episode/end_time_out"] == pytest.approx(2 / 3)
    assert out["episode/end_fall"] == pytest.approx(1 / 3)
    # env 1 is still running with return 4 and length 3; a new iteration starts empty
    assert float(stats.episode_return[1]) == 4.0 and float(stats.episode_length[1]) == 3.0
    assert stats.summary() == {}


def test_without_end_reasons_no_end_keys():
    stats = EpisodeStats(1, ("a",), "cpu")
    stats.update(torch.ones(1), torch.ones(1, dtype=torch.bool), torch.ones(1), torch.tensor(1, dtype=torch.int32))
    out = stats.summary()
    assert out["episode/length"] == 1.0 and not any(k.startswith("episode/end_") for k in out)

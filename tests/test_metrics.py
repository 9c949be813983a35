"""LVTE/AVTE on hand-worked trajectories, masks, seed aggregation and the Markdown table."""

import json
import math

import numpy as np
import pytest
import torch

from slr_warp.evaluation.metrics import (
    TrackingErrorAccumulator,
    aggregate_seeds,
    before_first_done,
    markdown_table,
    settle_mask,
    squared_errors,
    tracking_errors,
)

# T = 2 steps, N = 2 envs, all commanded (vx, vy, yaw rate) = (1.0, 0.0, 0.5).
COMMAND = np.tile(np.array([1.0, 0.0, 0.5]), (2, 2, 1))
VELOCITY = np.array([
    # step 0: env 0,          env 1
    [[0.8, 0.1, 0.5], [0.5, 0.5, 1.5]],
    # step 1
    [[1.0, 0.0, 0.3], [1.0, -0.3, 0.5]],
])
# Squared planar errors ||cmd_xy - v_xy||^2:
#   env 0: 0.2^2 + 0.1^2 = 0.05, then 0;   env 1: 0.5^2 + 0.5^2 = 0.5, then 0.3^2 = 0.09.
# Squared yaw errors: env 0: 0, then 0.2^2 = 0.04;   env 1: 1.0^2 = 1.0, then 0.


def test_squared_errors_by_hand():
    linear, angular = squared_errors(COMMAND, VELOCITY)
    np.testing.assert_allclose(linear.numpy(), [[0.05, 0.5], [0.0, 0.09]], atol=1e-12)
    np.testing.assert_allclose(angular.numpy(), [[0.0, 1.0], [0.04, 0.0]], atol=1e-12)


def test_all_valid_by_hand():
    result = tracking_errors(COMMAND, VELOCITY)
    assert result.lvte_norm == pytest.approx(0.64 / 4)  # (0.05 + 0 + 0.5 + 0.09) / 4 = 0.16
    assert result.avte == pytest.approx(1.04 / 4)  # (0 + 0.04 + 1.0 + 0) / 4 = 0.26
    np.testing.assert_allclose(result.lvte_norm_per_env, [0.025, 0.295])
    np.testing.assert_allclose(result.avte_per_env, [0.02, 0.5])
    stats = result.env_stats()
    assert stats["lvte_norm_env_mean"] == pytest.approx(0.16)
    assert stats["lvte_norm_env_std"] == pytest.approx(0.135)  # |0.295 - 0.025| / 2
    assert stats["avte_env_mean"] == pytest.approx(0.26)
    assert stats["avte_env_std"] == pytest.approx(0.24)  # |0.5 - 0.02| / 2
    assert result.valid_samples == 4 and result.valid_envs == 2


def test_lvte_norm_is_the_mean_squared_norm_and_per_component_the_component_mean():
    command = torch.zeros(1, 1, 3)
    velocity = torch.tensor([[[0.3, 0.4, 0.0]]])
    result = tracking_errors(command, velocity)
    assert result.lvte_norm == pytest.approx(0.25)  # 0.09 + 0.16
    assert result.lvte_per_component == pytest.approx(0.125)  # (0.09 + 0.16) / 2
    out = result.to_dict()
    assert out["lvte_norm"] == pytest.approx(0.25) and out["lvte_per_component"] == pytest.approx(0.125)


def test_results_written_before_the_labels_are_read_with_them():
    from slr_warp.evaluation.metrics import rename_legacy_lvte_keys

    old = {"lvte_mean": 0.2, "lvte_std": 0.01, "lvte_component_mean": 0.1, "standing_lvte": 0.6, "avte_mean": 0.3,
           "runs": [{"lvte": 0.2, "lvte_env_mean": 0.21, "lvte_per_env": [0.2], "seed": 1}], "lvte_norm": 5}
    assert rename_legacy_lvte_keys(old) == {
        "lvte_norm_mean": 0.2, "lvte_norm_std": 0.01, "lvte_per_component_mean": 0.1, "standing_lvte_norm": 0.6,
        "avte_mean": 0.3, "lvte_norm": 5,
        "runs": [{"lvte_norm": 0.2, "lvte_norm_env_mean": 0.21, "lvte_norm_per_env": [0.2], "seed": 1}]}


def test_mask_excludes_samples():
    valid = np.array([[True, False], [True, True]])  # (T, N): drop env 1 at step 0
    velocity = VELOCITY.copy()
    velocity[0, 1] = np.nan  # an excluded sample may hold anything
    result = tracking_errors(COMMAND, velocity, valid)
    assert result.lvte_norm == pytest.approx(0.14 / 3)  # (0.05 + 0 + 0.09) / 3
    assert result.avte == pytest.approx(0.04 / 3)
    np.testing.assert_allclose(result.lvte_norm_per_env, [0.025, 0.09])
    np.testing.assert_array_equal(result.valid_count_per_env, [2, 1])
    assert result.env_stats()["lvte_norm_env_mean"] == pytest.approx(0.0575)  # envs weigh the same


def test_env_without_valid_samples():
    valid = np.array([[True, False], [True, False]])
    result = tracking_errors(COMMAND, VELOCITY, valid)
    assert result.lvte_norm == pytest.approx(0.025) and result.valid_envs == 1
    assert math.isnan(result.lvte_norm_per_env[1])
    assert result.env_stats()["lvte_norm_env_std"] == 0.0
    out = result.to_dict(per_env=True)
    assert out["lvte_norm_per_env"] == [pytest.approx(0.025), None]
    json.dumps(out, allow_nan=False)
    empty = tracking_errors(COMMAND, VELOCITY, np.zeros((2, 2), dtype=bool))
    assert math.isnan(empty.lvte_norm) and empty.to_dict()["lvte_norm"] is None


def test_settle_mask_and_first_done():
    settle = settle_mask(4, 2, settle_steps=1)
    assert settle.shape == (4, 2) and settle.dtype == torch.bool
    assert settle.tolist() == [[False, False], [True, True], [True, True], [True, True]]
    done = torch.tensor([[0, 0], [0, 0], [1, 0], [0, 0]])
    alive = before_first_done(done)
    assert alive.tolist() == [[True, True], [True, True], [False, True], [False, True]]
    assert (settle & alive).sum() == 4
    assert not settle_mask(3, 1, settle_steps=5).any()


def test_settle_and_done_masks_in_the_metric():
    command = torch.zeros(4, 1, 3)
    velocity = torch.tensor([[[3.0, 0, 0]], [[0.1, 0, 0.2]], [[0.3, 0, 0.0]], [[5.0, 5.0, 5.0]]])
    done = torch.tensor([[0], [0], [0], [1]])
    valid = settle_mask(4, 1, 1) & before_first_done(done)
    result = tracking_errors(command, velocity, valid)
    assert result.lvte_norm == pytest.approx((0.01 + 0.09) / 2)
    assert result.avte == pytest.approx(0.04 / 2)


def test_accumulator_matches_the_trajectory_function():
    g = torch.Generator().manual_seed(0)
    command, velocity = torch.randn(6, 5, 3, generator=g), torch.randn(6, 5, 3, generator=g)
    valid = torch.rand(6, 5, generator=g) > 0.3
    accumulator = TrackingErrorAccumulator(5)
    for t in range(6):
        accumulator.update(command[t].float(), velocity[t].float(), valid[t])
    expected, got = tracking_errors(command, velocity, valid), accumulator.result()
    assert got.lvte_norm == pytest.approx(expected.lvte_norm, rel=1e-6)
    assert got.avte == pytest.approx(expected.avte, rel=1e-6)
    np.testing.assert_array_equal(got.valid_count_per_env, expected.valid_count_per_env)
    accumulator.reset()
    assert accumulator.result().valid_samples == 0


def test_aggregate_seeds_by_hand():
    seeds = [{"lvte_norm": 0.01, "avte": 0.1}, {"lvte_norm": 0.02, "avte": 0.3}, {"lvte_norm": 0.03, "avte": 0.2}]
    out = aggregate_seeds(seeds)
    assert out["seed_count"] == 3
    assert out["lvte_norm_mean"] == pytest.approx(0.02)
    assert out["lvte_norm_std"] == pytest.approx(math.sqrt(0.0002 / 3))  # population std
    assert out["avte_mean"] == pytest.approx(0.2)
    assert out["avte_std"] == pytest.approx(math.sqrt(0.02 / 3))
    assert out["lvte_norm_per_seed"] == pytest.approx([0.01, 0.02, 0.03])
    # the other convention, the mean over the two components, is half of each
    assert out["lvte_per_component_mean"] == pytest.approx(0.01)
    assert out["lvte_per_component_std"] == pytest.approx(math.sqrt(0.0002 / 3) / 2)
    assert out["lvte_per_component_per_seed"] == pytest.approx([0.005, 0.01, 0.015])
    sample = aggregate_seeds(seeds, ddof=1)
    assert sample["lvte_norm_std"] == pytest.approx(0.01) and sample["avte_std"] == pytest.approx(0.1)
    json.dumps(out, allow_nan=False)


def test_aggregate_seeds_takes_tracking_errors():
    one = tracking_errors(COMMAND, VELOCITY)
    two = tracking_errors(COMMAND, VELOCITY, np.array([[True, False], [True, True]]))
    out = aggregate_seeds([one, two])
    assert out["lvte_norm_mean"] == pytest.approx((0.16 + 0.14 / 3) / 2)
    assert out["avte_std"] == pytest.approx(abs(0.26 - 0.04 / 3) / 2)


def test_markdown_table():
    results = {
        ("slr", "[-1, 1]"): {"lvte_norm_mean": 0.011, "lvte_norm_std": 0.002, "avte_mean": 0.077,
                             "avte_std": 0.01, "seed_count": 3, "lvte_norm_per_seed": [0.01, 0.012]},
        ("ppo", "[-1, 1]"): {"lvte_norm_mean": 0.021, "lvte_norm_std": None, "avte_mean": 0.137,
                             "avte_std": 0.02, "seed_count": 3},
    }
    assert markdown_table(results) == (
        "| method | range | LVTE norm | AVTE | seed_count |\n"
        "|---|---|---|---|---|\n"
        "| slr | [-1, 1] | 0.011 ± 0.002 | 0.077 ± 0.010 | 3 |\n"
        "| ppo | [-1, 1] | 0.021 | 0.137 ± 0.020 | 3 |\n"
    )


def test_markdown_table_of_single_runs():
    results = {"slr|flat": tracking_errors(COMMAND, VELOCITY).to_dict()}
    table = markdown_table(results, columns=["lvte_norm", "lvte_per_component", "avte", "valid_samples", "missing"],
                           precision=2)
    assert table == (
        "| run | LVTE norm | LVTE per component | AVTE | valid_samples | missing |\n"
        "|---|---|---|---|---|---|\n"
        "| slr\\|flat | 0.16 | 0.08 | 0.26 | 4 | - |\n"
    )


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="shape"):
        tracking_errors(np.zeros((2, 2, 3)), np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="valid"):
        tracking_errors(np.zeros((2, 2, 3)), np.zeros((2, 2, 3)), np.ones((2, 3), dtype=bool))

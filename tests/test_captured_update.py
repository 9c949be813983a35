"""CapturedUpdate's static-buffer path (what a CUDA graph replays) does what PPO.update does.

On CPU no graph is captured; the same static index, advantage statistics and log sums are used
eagerly, so comparing against PPO.update on identical copies checks the buffer handling.
"""

import copy

import pytest
import torch

from slr_warp.algorithms.captured_update import CapturedUpdate
from slr_warp.algorithms.config import AlgorithmConfig, PPOConfig, SLRConfig
from slr_warp.algorithms.factory import build_algorithm, build_storage
from test_algorithms_ppo import ENVS, SHAPES, STEPS, _fill
from tiny_configs import SMALL


def _pair(method, normalization):
    cfg = AlgorithmConfig(
        method=method, network=SMALL, slr=SLRConfig(),
        ppo=PPOConfig(num_steps_per_env=STEPS, num_mini_batches=2, num_learning_epochs=3,
                      advantage_normalization=normalization),
    )
    torch.manual_seed(0)
    ppo = build_algorithm(cfg, SHAPES)
    twin = copy.deepcopy(ppo)
    return cfg, ppo, twin


@pytest.mark.parametrize("method,normalization", [("slr", "batch"), ("slr", "minibatch"), ("ppo", "batch")])
def test_static_buffer_path_matches_ppo_update_over_several_updates(method, normalization):
    cfg, ppo, twin = _pair(method, normalization)
    storage = build_storage(cfg, ENVS, SHAPES)
    twin_storage = build_storage(cfg, ENVS, SHAPES)
    updater = CapturedUpdate(twin, twin_storage, enabled=True, warm_up=2)
    assert not updater.use_graph  # CPU: eager
    for seed in range(3):  # several updates: the log sums must restart from zero each time
        torch.manual_seed(seed)  # same sampled actions in both rollouts
        _fill(ppo, storage, seed)
        torch.manual_seed(seed)
        _fill(twin, twin_storage, seed)
        torch.manual_seed(100 + seed)  # same permutations and negatives for both
        expected = ppo.update(storage)
        torch.manual_seed(100 + seed)
        got = updater.update()
        assert got.keys() == expected.keys()
        for key in expected:
            assert got[key] == pytest.approx(expected[key], rel=1e-5, abs=1e-7), key
        for (name, a), b in zip(ppo.policy.state_dict().items(), twin.policy.state_dict().values(), strict=True):
            torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-6, msg=name)
        assert twin_storage.step == 0  # cleared like PPO.update clears
    assert twin.learning_rate == pytest.approx(ppo.learning_rate)


def test_static_index_is_the_minibatch_that_was_trained_on():
    # a storage where only one sample carries a huge advantage: whichever minibatch holds it
    # must be the one gathered through the static index (checked via the logged surrogate)
    cfg, ppo, _ = _pair("ppo", "minibatch")
    storage = build_storage(cfg, ENVS, SHAPES)
    _fill(ppo, storage, 0)
    updater = CapturedUpdate(ppo, storage, warm_up=1)
    torch.manual_seed(7)
    indices = list(storage.minibatch_indices(cfg.ppo.num_mini_batches, cfg.ppo.num_learning_epochs))
    torch.manual_seed(7)
    seen = []
    original = ppo.minibatch_step

    def spy(batch, mean, std):
        seen.append(batch.obs.clone())
        return original(batch, mean, std)

    ppo.minibatch_step = spy
    updater.update()
    flat_obs = storage.obs.reshape(-1, SHAPES.obs_dim)
    assert len(seen) == len(indices)
    for obs, index in zip(seen, indices, strict=True):
        assert torch.equal(obs, flat_obs[index])

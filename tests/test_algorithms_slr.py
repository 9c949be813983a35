"""SLR triplet loss: both forms by hand, negatives, reset masking and gradient flow."""

import pytest
import torch
from torch import nn

from slr_warp.algorithms.config import SLRConfig
from slr_warp.algorithms.slr import (
    SLRLoss,
    masked_mean,
    sample_negative_indices,
    triplet_loss_paper,
    triplet_loss_released,
)
from slr_warp.algorithms.storage import Batch
from tiny_configs import SMALL, slr_policy


# Hand-picked 2-D latents. Sample 0: d_pos = ||(0,0)-(1,0)||^2 = 1, d_neg = ||(0,0)-(0,2)||^2 = 4.
# Sample 1: d_pos = ||(1,1)-(1,2)||^2 = 1, d_neg = ||(1,1)-(1,1.5)||^2 = 0.25.
ANCHOR = torch.tensor([[0.0, 0.0], [1.0, 1.0]])
PREDICTION = torch.tensor([[1.0, 0.0], [1.0, 2.0]])
NEGATIVE = torch.tensor([[0.0, 2.0], [1.0, 1.5]])


def test_paper_triplet_by_hand():
    loss = triplet_loss_paper(ANCHOR, PREDICTION, NEGATIVE, margin=1.0)
    # sample 0: max(1 - 4 + 1, 0) = 0 (hinge inactive); sample 1: max(1 - 0.25 + 1, 0) = 1.75
    assert torch.equal(loss, torch.tensor([0.0, 1.75]))
    assert masked_mean(loss, torch.ones(2)) == 0.875


def test_released_triplet_by_hand():
    loss = triplet_loss_released(ANCHOR, PREDICTION, NEGATIVE, margin=1.0)
    # sample 0: 1 + max(0, 1 - 4) = 1 (negative hinge inactive)
    # sample 1: 1 + max(0, 1 - 0.25) = 1.75
    assert torch.equal(loss, torch.tensor([1.0, 1.75]))
    assert masked_mean(loss, torch.ones(2)) == 1.375


def test_masked_mean_ignores_masked_and_handles_empty_mask():
    values = torch.tensor([1.0, 3.0, 100.0])
    assert masked_mean(values, torch.tensor([1.0, 1.0, 0.0])) == 2.0
    assert masked_mean(values, torch.zeros(3)) == 0.0


@pytest.mark.parametrize("batch_size", [2, 3, 7, 64])
def test_negative_indices_never_own_index(batch_size):
    generator = torch.Generator().manual_seed(1)
    own = torch.arange(batch_size)
    seen = torch.zeros(batch_size, batch_size, dtype=torch.bool)
    for _ in range(200):
        index = sample_negative_indices(batch_size, generator=generator)
        assert index.shape == (batch_size,) and index.min() >= 0 and index.max() < batch_size
        assert torch.all(index != own)
        seen[own, index] = True
    if batch_size <= 7:  # every other sample is drawn as a negative
        assert torch.equal(seen, ~torch.eye(batch_size, dtype=torch.bool))


def test_negative_indices_need_two_samples():
    with pytest.raises(ValueError):
        sample_negative_indices(1)


class _StubPolicy(nn.Module):
    """z = last history frame's first two entries; z~ = z + a."""

    def encode(self, history):
        return history[:, -1, :2]

    def predict_next_latent(self, latent, actions):
        return latent + actions


def _batch(history, next_history, actions, dones) -> Batch:
    size = actions.shape[0]
    zeros = torch.zeros(size)
    return Batch(
        obs=torch.zeros(size, 3),
        history=history,
        next_history=next_history,
        actions=actions,
        old_log_prob=zeros,
        old_values=zeros,
        old_mean=torch.zeros_like(actions),
        old_std=torch.ones_like(actions),
        returns=zeros,
        advantages=zeros,
        rewards=zeros,
        dones=dones,
        time_outs=zeros,
    )


def _stub_batch(dones):
    # z_t = 0 for both samples, so z~ = a: z~_0 = (0, 2), z~_1 = (1, 0.5).
    # z_{t+1}: sample 0 (0, 0), sample 1 (1, 0). With two samples the negative of each is the
    # other: d_neg = ||(0,0) - (1,0)||^2 = 1 for both. d_pos: 4 and 0.25.
    history = torch.zeros(2, 2, 3)
    next_history = torch.zeros(2, 2, 3)
    next_history[1, -1, 0] = 1.0
    actions = torch.tensor([[0.0, 2.0], [1.0, 0.5]])
    return _batch(history, next_history, actions, torch.tensor(dones))


def test_extension_paper_numbers_and_reset_mask():
    ext = SLRLoss(SLRConfig(variant="paper", coef=1.0, margin=1.0), model=_StubPolicy())
    loss, logs = ext.loss(_stub_batch([0.0, 0.0]), _StubPolicy())
    # per sample: max(4 - 1 + 1, 0) = 4, max(0.25 - 1 + 1, 0) = 0.25 -> mean 2.125
    assert loss.item() == 2.125 and logs["triplet"].item() == 2.125
    assert logs["negative_distance"].item() == 1.0
    # sample 1 ended its episode: its next history is a new episode's and is masked out
    loss, logs = ext.loss(_stub_batch([0.0, 1.0]), _StubPolicy())
    assert loss.item() == 4.0 and logs["valid_fraction"].item() == 0.5
    loss, _ = ext.loss(_stub_batch([1.0, 1.0]), _StubPolicy())
    assert loss.item() == 0.0


def test_extension_released_numbers_and_coefficient():
    ext = SLRLoss(SLRConfig(variant="released", coef=1e-3, margin=2.0), model=_StubPolicy())
    loss, logs = ext.loss(_stub_batch([0.0, 0.0]), _StubPolicy())
    # per sample: 4 + max(0, 2 - 1) = 5, 0.25 + 1 = 1.25 -> mean 3.125, times 1e-3
    assert logs["triplet"].item() == 3.125
    assert loss.item() == pytest.approx(3.125e-3, rel=1e-6)


def _random_batch(size=8, obs_dim=5, history_length=3, action_dim=2, seed=0) -> Batch:
    g = torch.Generator().manual_seed(seed)
    dones = torch.zeros(size)
    dones[0] = 1.0
    batch = _batch(
        torch.randn(size, history_length, obs_dim, generator=g),
        torch.randn(size, history_length, obs_dim, generator=g),
        torch.randn(size, action_dim, generator=g),
        dones,
    )
    batch.obs = torch.randn(size, obs_dim, generator=g)
    return batch


def _grads(module: nn.Module) -> list[torch.Tensor]:
    return [torch.zeros_like(p) if p.grad is None else p.grad for p in module.parameters()]


def _is_zero(module: nn.Module) -> bool:
    return all(torch.count_nonzero(g) == 0 for g in _grads(module))


def test_triplet_loss_trains_encoder_and_transition_not_actor():
    torch.manual_seed(0)
    policy = slr_policy(5, 2, 3, SMALL)
    loss, _ = SLRLoss().loss(_random_batch(), policy)
    assert loss.item() > 0.0
    loss.backward()
    assert not _is_zero(policy.blocks["slr"].encoder)
    assert not _is_zero(policy.blocks["slr"].transition)
    assert _is_zero(policy.actor) and _is_zero(policy.critic) and policy.log_std.grad is None


@pytest.mark.parametrize("detach_next_latent", [False, True])
def test_gradient_through_next_history_follows_config(detach_next_latent):
    torch.manual_seed(0)
    policy = slr_policy(5, 2, 3, SMALL)
    batch = _random_batch()
    batch.next_history.requires_grad_(True)
    cfg = SLRConfig(detach_negative=True, detach_next_latent=detach_next_latent)
    loss, _ = SLRLoss(cfg).loss(batch, policy)
    loss.backward()
    grad = batch.next_history.grad
    reaches_next_history = grad is not None and torch.count_nonzero(grad) > 0
    assert reaches_next_history == (not detach_next_latent)

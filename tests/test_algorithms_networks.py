"""Networks: shapes, initial std and which losses reach the encoder."""

import torch
from torch import nn

from slr_warp.algorithms.config import NetworkConfig, paper_network, released_network
from slr_warp.algorithms.networks import ActorCritic, mlp
from tiny_configs import slr_policy

SMALL = NetworkConfig(
    actor_hidden_dims=(16, 16),
    critic_hidden_dims=(16,),
    encoder_hidden_dims=(16,),
    transition_hidden_dims=(16,),
    latent_dim=4,
)


def _inputs(batch=6, obs_dim=45, history_length=10, action_dim=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randn(batch, obs_dim, generator=g),
        torch.randn(batch, history_length, obs_dim, generator=g),
        torch.randn(batch, action_dim, generator=g),
    )


def _linear_shapes(net: nn.Sequential) -> list[tuple[int, int]]:
    return [(m.in_features, m.out_features) for m in net if isinstance(m, nn.Linear)]


def test_mlp_elu_between_layers_and_linear_output():
    net = mlp(3, [8, 4], 2)
    assert _linear_shapes(net) == [(3, 8), (8, 4), (4, 2)]
    assert isinstance(net[1], nn.ELU) and isinstance(net[-1], nn.Linear)


def test_paper_sizes():
    policy = slr_policy(45, 12, 10, paper_network())
    assert _linear_shapes(policy.blocks["slr"].encoder) == [(450, 256), (256, 128), (128, 20)]
    assert _linear_shapes(policy.actor) == [(65, 512), (512, 256), (256, 128), (128, 12)]
    assert _linear_shapes(policy.critic) == [(65, 512), (512, 256), (256, 128), (128, 1)]
    assert _linear_shapes(policy.blocks["slr"].transition) == [(32, 256), (256, 128), (128, 20)]
    released = slr_policy(45, 12, 10, released_network())
    assert _linear_shapes(released.blocks["slr"].encoder) == [(450, 256), (256, 128), (128, 64), (64, 20)]
    assert _linear_shapes(released.blocks["slr"].transition) == [(32, 32), (32, 20)]
    assert torch.allclose(policy.action_std, torch.ones(12))


def test_act_shapes_and_inference_is_mean():
    torch.manual_seed(0)
    policy = slr_policy(45, 12, 10, SMALL)
    obs, history, actions = _inputs()
    step = policy.act(obs, history)
    assert (
        step.actions.shape == (6, 12) and step.mean.shape == (6, 12) and step.std.shape == (6, 12)
    )
    assert step.log_prob.shape == (6,) and step.value.shape == (6,)
    assert torch.equal(policy.act_inference(obs, history), step.mean)
    ev = policy.evaluate(obs, history, step.actions)
    assert torch.allclose(ev.log_prob, step.log_prob) and torch.allclose(ev.value, step.value)
    # entropy of a unit-std diagonal Gaussian: 12 * 0.5 * log(2 pi e)
    assert torch.allclose(
        ev.entropy, torch.full((6,), 6.0 * torch.log(torch.tensor(2 * torch.pi * torch.e)))
    )
    assert policy.encode(history).shape == (6, 4)
    assert torch.equal(policy.encode(history), policy.encode(history.flatten(1)))


def test_actor_loss_gives_zero_gradient_to_encoder():
    torch.manual_seed(0)
    policy = slr_policy(45, 12, 10, SMALL)
    obs, history, actions = _inputs()
    ev = policy.evaluate(obs, history, actions)
    (
        -(ev.log_prob.mean())
        - ev.entropy.mean()
        + policy.act_inference(obs, history).square().mean()
    ).backward()
    assert all(
        p.grad is None or torch.count_nonzero(p.grad) == 0 for p in policy.blocks["slr"].encoder.parameters()
    )
    assert any(
        p.grad is not None and torch.count_nonzero(p.grad) > 0 for p in policy.actor.parameters()
    )


def test_critic_loss_reaches_encoder():
    torch.manual_seed(0)
    policy = slr_policy(45, 12, 10, SMALL)
    obs, history, _ = _inputs()
    policy.value(obs, history).square().mean().backward()
    assert all(
        p.grad is not None and torch.count_nonzero(p.grad) > 0 for p in policy.blocks["slr"].encoder.parameters()
    )
    assert all(p.grad is None for p in policy.actor.parameters())


def test_plain_actor_critic_ignores_history():
    torch.manual_seed(0)
    policy = ActorCritic(45, 12, SMALL)
    obs, history, _ = _inputs()
    step = policy.act(obs, None)
    assert step.actions.shape == (6, 12) and step.value.shape == (6,)
    assert torch.equal(policy.act_inference(obs, history), policy.act_inference(obs))


def test_every_declared_activation_is_built():
    from slr_warp.algorithms.config import ACTIVATIONS
    from slr_warp.algorithms.networks import _ACTIVATIONS, mlp

    assert set(_ACTIVATIONS) == set(ACTIVATIONS)
    for name in ACTIVATIONS:
        assert isinstance(mlp(3, (4,), 2, name)[1], _ACTIVATIONS[name])

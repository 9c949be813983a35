"""Latent methods: forward shapes, what the training path reads, and where gradient flows."""

import dataclasses

import pytest
import torch

from slr_warp.algorithms.config import (
    AlgorithmConfig,
    HIMConfig,
    ImplicitConfig,
    PPOConfig,
)
from slr_warp.algorithms.factory import build_algorithm_and_spec
from slr_warp.algorithms.methods import LatentActorCritic
from slr_warp.algorithms.shapes import EnvShapes
from slr_warp.algorithms.storage import Batch
from tiny_configs import SMALL

O, A, H, B = 45, 12, 10, 6
SHAPES = EnvShapes(O, A, H, privileged_dim=10, height_scan_dim=187)
COMPOSITE = ("implicit", "explicit", "slr_explicit", "slr_implicit", "him")
# deployed latent size: slr 4, implicit 8, explicit 3 + 10, him 3 + 16
LATENT = {"implicit": 8, "explicit": 10, "slr_explicit": 14, "slr_implicit": 12, "him": 19}
# critic input beyond o_t: the critic copies of the latents, or HIM's [v, e_t]
CRITIC_EXTRA = {"implicit": 8, "explicit": 10, "slr_explicit": 14, "slr_implicit": 12, "him": 13}


def small_cfg(method: str, **sections) -> AlgorithmConfig:
    return AlgorithmConfig(
        method=method,
        network=SMALL,
        ppo=PPOConfig(num_steps_per_env=4, num_mini_batches=2, num_learning_epochs=1),
        **sections,
    )


def build(method: str, seed: int = 0, **sections):
    torch.manual_seed(seed)
    return build_algorithm_and_spec(small_cfg(method, **sections), SHAPES)


def random_extras(spec, batch: int = B, seed: int = 1) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    extras = {}
    for name, shape in spec.extra_fields.items():
        if name == "privileged_valid":
            extras[name] = torch.ones(batch)
        else:
            extras[name] = torch.randn(batch, *shape, generator=g)
    return extras


def random_batch(spec, batch: int = B, seed: int = 2) -> Batch:
    g = torch.Generator().manual_seed(seed)
    n = lambda *shape: torch.randn(*shape, generator=g)  # noqa: E731
    dones = torch.zeros(batch)
    dones[0] = 1.0
    return Batch(
        obs=n(batch, O), history=n(batch, H, O), next_history=n(batch, H, O), actions=n(batch, A),
        old_log_prob=n(batch), old_values=n(batch), old_mean=n(batch, A), old_std=torch.ones(batch, A),
        returns=n(batch), advantages=n(batch), rewards=n(batch), dones=dones, time_outs=torch.zeros(batch),
        extras=random_extras(spec, batch),
    )


def grad_modules(policy: torch.nn.Module, loss: torch.Tensor) -> set[str]:
    """Names (up to the module holding them) of the parameters that receive non-zero gradient."""
    policy.zero_grad(set_to_none=True)
    loss.backward()
    out = set()
    for name, p in policy.named_parameters():
        if p.grad is not None and p.grad.abs().sum() > 0:
            parts = name.split(".")
            out.add(".".join(parts[:3]) if parts[0] == "blocks" else parts[0])
    return out


@pytest.mark.parametrize("method", COMPOSITE)
def test_forward_shapes(method):
    ppo, spec = build(method)
    policy = ppo.policy
    assert isinstance(policy, LatentActorCritic) and spec.uses_history
    batch = random_batch(spec)
    step = policy.act(batch.obs, batch.history, batch.extras)
    assert step.actions.shape == (B, A) and step.mean.shape == (B, A) and step.std.shape == (B, A)
    assert step.log_prob.shape == (B,) and step.value.shape == (B,)
    ev = policy.evaluate(batch.obs, batch.history, batch.actions, batch.extras)
    assert ev.log_prob.shape == ev.entropy.shape == ev.value.shape == (B,)
    assert policy.value(batch.obs, batch.history, batch.extras).shape == (B,)
    assert policy.act_inference(batch.obs, batch.history).shape == (B, A)
    assert policy.encode(batch.history).shape == (B, LATENT[method])
    assert policy.actor[0].in_features == O + LATENT[method]
    assert policy.critic[0].in_features == O + CRITIC_EXTRA[method]
    assert policy.inference_encoder()(batch.history.flatten(1)).shape == (B, LATENT[method])


@pytest.mark.parametrize("method", COMPOSITE)
def test_inference_reads_proprioception_only(method):
    ppo, spec = build(method)
    policy = ppo.policy
    batch = random_batch(spec)
    mean = policy.act_inference(batch.obs, batch.history)
    # the deployed path equals the actor on [o_t, encode(o^H)] and needs no extras at all
    torch.testing.assert_close(mean, policy.actor(torch.cat((batch.obs, policy.encode(batch.history)), -1)))
    if method in ("implicit", "slr_implicit", "him"):  # teacher or privileged critic in training
        with pytest.raises(ValueError, match="during training"):
            policy.evaluate(batch.obs, batch.history, batch.actions, None)
    else:  # the estimate's targets are needed by its loss only
        policy.evaluate(batch.obs, batch.history, batch.actions, None)


def test_explicit_and_him_actors_ignore_privileged_values():
    for method in ("explicit", "him"):
        ppo, spec = build(method)
        batch = random_batch(spec)
        a = ppo.policy.evaluate(batch.obs, batch.history, batch.actions, random_extras(spec, seed=3))
        b = ppo.policy.evaluate(batch.obs, batch.history, batch.actions, random_extras(spec, seed=4))
        torch.testing.assert_close(a.mean, b.mean)  # the actor reads estimates, not truths
        train = ppo.policy.evaluate(batch.obs, batch.history, batch.actions, batch.extras).mean
        torch.testing.assert_close(train, ppo.policy.act_inference(batch.obs, batch.history))


def test_implicit_trains_with_the_teacher_and_deploys_the_student():
    ppo, spec = build("implicit")
    policy, batch = ppo.policy, random_batch(spec)
    block = policy.blocks["implicit"]
    teacher = block.teacher_latent(batch.extras)
    train_mean = policy.evaluate(batch.obs, batch.history, batch.actions, batch.extras).mean
    torch.testing.assert_close(train_mean, policy.actor(torch.cat((batch.obs, teacher), -1)))
    other = dict(batch.extras, privileged=batch.extras["privileged"] + 1.0)
    assert not torch.allclose(policy.evaluate(batch.obs, batch.history, batch.actions, other).mean, train_mean)
    student = block.student_latent(batch.history)
    torch.testing.assert_close(
        policy.act_inference(batch.obs, batch.history), policy.actor(torch.cat((batch.obs, student), -1))
    )


def _ppo_loss(ppo, batch):
    return ppo._ppo_loss(batch)[0]


def _extension_loss(ppo, name, batch):
    return ppo.extensions[name].loss(batch, ppo.policy)[0]


# Which modules each loss reaches: PPO's loss (surrogate + value + entropy), then each extension.
ROUTES = {
    "explicit": {
        "ppo": {"actor", "critic", "log_std"},
        "explicit": {"blocks.explicit.estimator"},
    },
    "implicit": {
        "ppo": {"actor", "critic", "log_std", "blocks.implicit.teacher"},
        "implicit": {"blocks.implicit.teacher", "blocks.implicit.student"},
    },
    "slr_explicit": {
        "ppo": {"actor", "critic", "log_std", "blocks.slr.encoder"},
        "slr": {"blocks.slr.encoder", "blocks.slr.transition"},
        "explicit": {"blocks.explicit.estimator"},
    },
    "slr_implicit": {
        "ppo": {"actor", "critic", "log_std", "blocks.slr.encoder", "blocks.implicit.teacher"},
        "slr": {"blocks.slr.encoder", "blocks.slr.transition"},
        "implicit": {"blocks.implicit.teacher", "blocks.implicit.student"},
    },
    "him": {
        "ppo": {"actor", "critic", "log_std"},
        "him": {"blocks.him.encoder", "blocks.him.target", "blocks.him.prototypes"},
    },
}


@pytest.mark.parametrize("method", COMPOSITE)
def test_gradient_routing(method):
    ppo, spec = build(method)
    batch = random_batch(spec)
    assert set(ppo.extensions) == set(ROUTES[method]) - {"ppo"}
    assert grad_modules(ppo.policy, _ppo_loss(ppo, batch)) == ROUTES[method]["ppo"]
    for name in ppo.extensions:
        assert grad_modules(ppo.policy, _extension_loss(ppo, name, batch)) == ROUTES[method][name], name


def test_implicit_student_and_regulariser_each_train_one_network():
    student_only = ImplicitConfig(student_coef=1.0, regularization_coef=0.0)
    ppo, spec = build("implicit", implicit=student_only)
    batch = random_batch(spec)
    assert grad_modules(ppo.policy, _extension_loss(ppo, "implicit", batch)) == {"blocks.implicit.student"}
    reg_only = ImplicitConfig(student_coef=0.0, regularization_coef=0.1)
    ppo, spec = build("implicit", implicit=reg_only)
    assert grad_modules(ppo.policy, _extension_loss(ppo, "implicit", batch)) == {"blocks.implicit.teacher"}


def test_him_velocity_and_swap_losses_reach_their_networks():
    velocity_only = HIMConfig(velocity_coef=1.0, swap_coef=0.0)
    ppo, spec = build("him", him=velocity_only)
    batch = random_batch(spec)
    assert grad_modules(ppo.policy, _extension_loss(ppo, "him", batch)) == {"blocks.him.encoder"}
    swap_only = HIMConfig(velocity_coef=0.0, swap_coef=1.0)
    ppo, spec = build("him", him=swap_only)
    assert grad_modules(ppo.policy, _extension_loss(ppo, "him", batch)) == {
        "blocks.him.encoder", "blocks.him.target", "blocks.him.prototypes"
    }


def test_him_critic_is_privileged_and_can_read_the_height_scan():
    ppo, spec = build("him")
    assert set(spec.extra_fields) == {"base_lin_vel", "privileged"}
    batch = random_batch(spec)
    v = ppo.policy.value(batch.obs, batch.history, batch.extras)
    shifted = dict(batch.extras, base_lin_vel=batch.extras["base_lin_vel"] + 1.0)
    assert not torch.allclose(v, ppo.policy.value(batch.obs, batch.history, shifted))
    from slr_warp.algorithms.config import PrivilegedConfig

    ppo, spec = build("him", privileged=PrivilegedConfig(critic_height_scan=True))
    assert spec.extra_fields["height_scan"] == (187,)
    assert ppo.policy.critic[0].in_features == O + 3 + 10 + 187


def test_composite_state_dict_round_trips():
    for method in COMPOSITE:
        a, _ = build(method, seed=0)
        b, _ = build(method, seed=1)
        b.policy.load_state_dict(a.policy.state_dict())
        for (name, x), y in zip(a.policy.state_dict().items(), b.policy.state_dict().values(), strict=True):
            assert torch.equal(x, y), (method, name)


def test_configs_validate():
    from slr_warp.algorithms.config import ExplicitConfig
    from slr_warp.config_fields import config_problems

    assert config_problems(AlgorithmConfig(method="rma")) == [
        "method must be one of slr, ppo, implicit, explicit, slr_explicit, slr_implicit, him, got 'rma'"]
    assert config_problems(ExplicitConfig(targets=("terrain",))) == [
        "targets (the estimated quantities) must be made of one of base_lin_vel, privileged, got ('terrain',)"]
    velocity_only = ExplicitConfig(targets=("base_lin_vel",))
    ppo, spec = build("explicit", explicit=velocity_only)
    assert set(spec.extra_fields) == {"base_lin_vel"}
    assert ppo.policy.encode(torch.zeros(2, H, O)).shape == (2, 3)
    assert dataclasses.asdict(velocity_only)["targets"] == ("base_lin_vel",)

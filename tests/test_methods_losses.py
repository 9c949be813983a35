"""Losses of the latent methods by hand, Sinkhorn-Knopp, and full PPO updates with them."""

import dataclasses
import math

import pytest
import torch

from slr_warp.algorithms.config import (
    AlgorithmConfig,
    ExplicitConfig,
    HIMConfig,
    ImplicitConfig,
    PPOConfig,
)
from slr_warp.algorithms.factory import build_algorithm_and_spec, build_storage
from slr_warp.algorithms.methods import sinkhorn_knopp, swapped_prediction_loss
from slr_warp.algorithms.shapes import EnvShapes
from slr_warp.algorithms.storage import Batch
from tiny_configs import SMALL

O, A, H, ENVS, STEPS = 45, 12, 10, 6, 4
SHAPES = EnvShapes(O, A, H, privileged_dim=10, height_scan_dim=187)


def small_cfg(method: str, **sections) -> AlgorithmConfig:
    """Small networks everywhere; ``sections`` replace whole method sections."""
    small = {
        "explicit": ExplicitConfig(hidden_dims=(16,)),
        "implicit": ImplicitConfig(teacher_hidden_dims=(16,), student_hidden_dims=(16,)),
        "him": HIMConfig(encoder_hidden_dims=(16,), target_hidden_dims=(16,)),
    }
    return AlgorithmConfig(
        method=method,
        network=SMALL,
        ppo=PPOConfig(num_steps_per_env=STEPS, num_mini_batches=2, num_learning_epochs=2),
        **{**small, **sections},
    )


def constant_output(module: torch.nn.Sequential, value: torch.Tensor) -> None:
    """Make an MLP output ``value`` whatever its input (zero last weights, bias = value)."""
    last = module[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(value)


def batch_with(extras, dones=None, size=3) -> Batch:
    z = torch.zeros(size)
    return Batch(
        obs=torch.zeros(size, O), history=torch.randn(size, H, O), next_history=torch.randn(size, H, O),
        actions=torch.zeros(size, A), old_log_prob=z, old_values=z, old_mean=torch.zeros(size, A),
        old_std=torch.ones(size, A), returns=z, advantages=z, rewards=z,
        dones=z if dones is None else dones, time_outs=z, extras=extras,
    )


# ---------------------------------------------------------------- explicit
def test_explicit_mse_by_hand_masks_stale_privileged_columns():
    ppo, _ = build_algorithm_and_spec(small_cfg("explicit", explicit=ExplicitConfig(hidden_dims=(16,), coef=2.0, targets=("base_lin_vel", "privileged"))), SHAPES)
    block = ppo.policy.blocks["explicit"]
    estimate = torch.zeros(13)
    estimate[0] = 1.0  # v~_x = 1, everything else 0
    constant_output(block.estimator, estimate)
    velocity = torch.zeros(3, 3)
    privileged = torch.zeros(3, 10)
    privileged[:, 0] = 2.0  # friction 2 in every sample
    valid = torch.tensor([1.0, 1.0, 0.0])  # sample 2's e_t is stale
    batch = batch_with({"base_lin_vel": velocity, "privileged": privileged, "privileged_valid": valid})
    loss, logs = ppo.extensions["explicit"].loss(batch, ppo.policy)
    # squared errors: velocity column x: 1 in 3 samples (9 velocity entries, all used);
    # friction: 4 in the 2 valid samples (20 privileged entries used) -> (3 + 8) / 29
    assert logs["mse"].item() == pytest.approx(11.0 / 29.0)
    assert loss.item() == pytest.approx(2.0 * 11.0 / 29.0)
    assert logs["mse_base_lin_vel"].item() == pytest.approx(3.0 / 9.0)
    assert logs["mse_privileged"].item() == pytest.approx(8.0 / 20.0)


# ---------------------------------------------------------------- implicit
def test_implicit_losses_by_hand():
    cfg = ImplicitConfig(
        latent_dim=2, teacher_hidden_dims=(16,), student_hidden_dims=(16,), student_coef=1.0,
        regularization_coef=0.1,
    )
    ppo, _ = build_algorithm_and_spec(small_cfg("implicit", implicit=cfg), SHAPES)
    block = ppo.policy.blocks["implicit"]
    constant_output(block.teacher, torch.tensor([1.0, 2.0]))
    constant_output(block.student, torch.tensor([0.0, 0.0]))
    extras = {"privileged": torch.randn(3, 10), "privileged_valid": torch.tensor([1.0, 0.0, 1.0])}
    loss, logs = ppo.extensions["implicit"].loss(batch_with(extras), ppo.policy)
    # ||l^ - l||^2 = 1 + 4 = 5 in each valid sample
    assert logs["student"].item() == pytest.approx(5.0)
    assert logs["regularization"].item() == pytest.approx(5.0)
    assert logs["valid_fraction"].item() == pytest.approx(2.0 / 3.0)
    assert loss.item() == pytest.approx(5.0 + 0.1 * 5.0)


# ---------------------------------------------------------------- HIM
def test_sinkhorn_rows_sum_to_one_and_prototypes_share_the_mass():
    g = torch.Generator().manual_seed(0)
    scores = torch.nn.functional.normalize(torch.randn(64, 8, generator=g), dim=-1)
    codes = sinkhorn_knopp(scores, epsilon=0.05, iterations=50)
    torch.testing.assert_close(codes.sum(1), torch.ones(64))
    torch.testing.assert_close(codes.sum(0), torch.full((8,), 64 / 8), rtol=1e-3, atol=1e-3)
    assert torch.all(codes >= 0)


def test_sinkhorn_weights_drop_samples_exactly():
    g = torch.Generator().manual_seed(1)
    scores = torch.randn(10, 4, generator=g)
    weights = torch.ones(10)
    weights[[2, 7]] = 0.0
    codes = sinkhorn_knopp(scores, 0.1, 3, weights)
    assert torch.all(codes[[2, 7]] == 0)
    kept = weights.bool()
    torch.testing.assert_close(codes[kept], sinkhorn_knopp(scores[kept], 0.1, 3))


def test_swapped_prediction_by_hand():
    # two samples on two orthogonal prototypes; eps small -> codes one-hot on the own prototype
    cfg = HIMConfig(temperature=1.0, sinkhorn_epsilon=0.01, sinkhorn_iterations=3)
    scores = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    loss = swapped_prediction_loss(scores, scores, cfg)
    # -log softmax([1, 0])[0] = log(1 + e^-1) for each view
    torch.testing.assert_close(loss, torch.full((2,), math.log(1.0 + math.exp(-1.0))))
    swapped_targets = scores.flip(0)  # the next state says the other prototype
    assert torch.all(swapped_prediction_loss(scores, swapped_targets, cfg) > loss + 0.5)


def test_him_loss_skips_episode_ends_and_regresses_velocity():
    ppo, spec = build_algorithm_and_spec(small_cfg("him"), SHAPES)
    block = ppo.policy.blocks["him"]
    velocity = torch.tensor([[1.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    extras = {"base_lin_vel": velocity, "privileged": torch.zeros(3, 10)}
    out = torch.zeros(3 + 16)
    out[3] = 1.0
    constant_output(block.encoder.net, out)  # v~ = 0, z = e_0 for every sample
    batch = batch_with(extras, dones=torch.tensor([0.0, 1.0, 0.0]))
    him = ppo.extensions["him"]
    loss, logs = him.loss(batch, ppo.policy)
    # v~ = 0: the mean of the squared targets over every sample and axis, (1 + 9 + 4) / 9
    assert logs["velocity"].item() == pytest.approx(14.0 / 9.0)
    assert logs["valid_fraction"].item() == pytest.approx(2.0 / 3.0)
    assert math.isfinite(logs["swap"].item()) and logs["swap"].item() > 0.0
    # the swapped prediction skips sample 1, whose episode ended: its next state changes nothing,
    # a kept sample's next state does
    for sample, counts in ((1, False), (0, True)):
        moved = batch.next_history.clone()
        moved[sample] += 3.0
        _, moved_logs = him.loss(dataclasses.replace(batch, next_history=moved), ppo.policy)
        assert (moved_logs["swap"].item() != pytest.approx(logs["swap"].item(), rel=1e-6)) == counts, sample
    v, z = block.estimate(torch.randn(5, H, O))
    torch.testing.assert_close(z.norm(dim=-1), torch.ones(5))


# ---------------------------------------------------------------- PPO updates
def fill(ppo, storage, spec, seed=0):
    """A random rollout with the method's extras, collected under inference mode."""
    g = torch.Generator().manual_seed(seed)

    def extras():
        out = {}
        for name, shape in spec.extra_fields.items():
            out[name] = (torch.rand(ENVS, generator=g) > 0.2).float() if name == "privileged_valid" else (
                torch.randn(ENVS, *shape, generator=g))
        return out

    with torch.inference_mode():
        obs, history = torch.randn(ENVS, O, generator=g), torch.randn(ENVS, H, O, generator=g)
        for t in range(STEPS):
            ex = extras()
            step = ppo.policy.act(obs, history, ex)
            storage.add_policy_step(obs, history, step.actions, step.log_prob, step.value, step.mean, step.std, ex)
            obs = torch.randn(ENVS, O, generator=g)
            history = torch.cat((history[:, 1:], obs[:, None]), dim=1)
            dones = torch.zeros(ENVS, dtype=torch.bool)
            dones[t % ENVS] = True
            storage.add_env_step(torch.randn(ENVS, generator=g), dones, torch.zeros(ENVS), history)
        ppo.compute_returns(storage, obs, history, extras())


EXPECTED_LOGS = {
    "implicit": {"implicit/student", "implicit/regularization", "implicit/valid_fraction"},
    "explicit": {"explicit/mse", "explicit/mse_privileged"},
    "him": {"him/velocity", "him/swap", "him/valid_fraction"},
}
SLR_LOGS = {"slr/triplet", "slr/positive_distance", "slr/negative_distance", "slr/valid_fraction"}
EXPECTED_LOGS["slr_explicit"] = SLR_LOGS | EXPECTED_LOGS["explicit"]
EXPECTED_LOGS["slr_implicit"] = SLR_LOGS | EXPECTED_LOGS["implicit"]


def trained(method, seed=0, **sections):
    torch.manual_seed(seed)
    cfg = small_cfg(method, **sections)
    ppo, spec = build_algorithm_and_spec(cfg, SHAPES)
    storage = build_storage(cfg, ENVS, SHAPES, spec=spec)
    assert set(storage.extras) == set(spec.extra_fields)
    fill(ppo, storage, spec, seed)
    before = {k: v.clone() for k, v in ppo.policy.state_dict().items()}
    return ppo, before, ppo.update(storage)


def changed(ppo, before, prefix):
    return any(
        not torch.equal(before[k], v) for k, v in ppo.policy.state_dict().items() if k.startswith(prefix)
    )


@pytest.mark.parametrize("method", sorted(EXPECTED_LOGS))
def test_update_logs_every_loss_and_trains_every_network(method):
    ppo, before, logs = trained(method)
    assert set(logs) == {"surrogate", "value", "entropy", "kl", "clip_fraction", "lr"} | EXPECTED_LOGS[method]
    assert all(math.isfinite(v) for v in logs.values())
    for prefix in ("actor.", "critic.", "log_std", *(f"blocks.{b}." for b in ppo.policy.blocks)):
        assert changed(ppo, before, prefix), prefix


def test_estimators_learn_only_from_their_own_losses():
    # with the estimation loss switched off, a full update leaves the estimator exactly as it was
    ppo, before, _ = trained("explicit", explicit=ExplicitConfig(coef=0.0))
    assert changed(ppo, before, "actor.") and not changed(ppo, before, "blocks.explicit.")
    ppo, before, _ = trained("him", him=HIMConfig(velocity_coef=0.0, swap_coef=0.0))
    assert changed(ppo, before, "critic.") and not changed(ppo, before, "blocks.him.")
    ppo, before, _ = trained("implicit", implicit=ImplicitConfig(student_coef=0.0, regularization_coef=0.0))
    assert changed(ppo, before, "blocks.implicit.teacher") and not changed(ppo, before, "blocks.implicit.student")


def test_estimators_have_their_own_optimizer_group():
    for method, lr, clip, n in (("explicit", 1e-3, 1.0, 4), ("him", 1e-3, 10.0, 9)):
        ppo, _, logs = trained(method)
        groups = ppo.optimizer.param_groups
        assert len(groups) == 2
        assert groups[1]["lr"] == lr and groups[1]["max_grad_norm"] == clip and not groups[1]["adaptive"]
        assert len(groups[1]["params"]) == n
        assert groups[0]["lr"] == logs["lr"]  # only PPO's group follows the KL schedule
        ids = [id(p) for g in groups for p in g["params"]]
        assert len(ids) == len(set(ids)) == len(list(ppo.policy.parameters()))
    ppo, _, _ = trained("explicit", explicit=ExplicitConfig(learning_rate=None))
    assert len(ppo.optimizer.param_groups) == 1


def test_state_round_trip_through_a_file_with_groups(tmp_path):
    from slr_warp.runners.checkpoint import write_atomic

    ppo, _, _ = trained("slr_explicit")
    write_atomic(tmp_path / "m.pt", ppo.state_dict())
    torch.manual_seed(5)
    fresh, _ = build_algorithm_and_spec(small_cfg("slr_explicit"), SHAPES)
    fresh.load_state_dict(torch.load(tmp_path / "m.pt", weights_only=True))
    for (name, a), b in zip(ppo.policy.state_dict().items(), fresh.policy.state_dict().values(), strict=True):
        assert torch.equal(a, b), name
    assert [g["lr"] for g in fresh.optimizer.param_groups] == [g["lr"] for g in ppo.optimizer.param_groups]
    assert set(fresh.state_dict()["extensions"]) == {"slr", "explicit"}

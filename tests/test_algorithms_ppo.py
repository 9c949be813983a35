"""PPO: KL-adaptive learning rate, the update on random data, state round trip, reproducibility."""

import math

import pytest
import torch

from slr_warp.algorithms.config import AlgorithmConfig, PPOConfig, SLRConfig
from slr_warp.algorithms.factory import build_algorithm, build_storage
from slr_warp.algorithms.ppo import PPO, adaptive_learning_rate_, gaussian_kl
from slr_warp.algorithms.shapes import EnvShapes
from slr_warp.algorithms.storage import RolloutStorage
from tiny_configs import SMALL

OBS, ACT, HIST, ENVS, STEPS = 5, 2, 3, 8, 4
SHAPES = EnvShapes(OBS, ACT, HIST, privileged_dim=10, height_scan_dim=0)


def adaptive_learning_rate(learning_rate, kl, desired_kl, factor=1.5, lr_min=1e-5, lr_max=1e-2):
    """rsl_rl's KL rule in plain Python, the reference for the on-device rule."""
    if kl > 2.0 * desired_kl:
        learning_rate = learning_rate / factor
    elif 0.0 < kl < desired_kl / 2.0:
        learning_rate = learning_rate * factor
    return min(max(learning_rate, lr_min), lr_max)


def test_adaptive_learning_rate_cases_and_clamping():
    desired = 0.01

    def device_rule(lr, kl, desired_kl):  # the on-device rule, read back
        return float(adaptive_learning_rate_(torch.tensor(lr, dtype=torch.float64), torch.tensor(kl), desired_kl))

    assert device_rule(1e-3, 0.05, desired) == pytest.approx(
        1e-3 / 1.5
    )  # kl > 2 * desired
    assert device_rule(1e-3, 0.001, desired) == pytest.approx(1.5e-3)  # kl < desired / 2
    assert device_rule(1e-3, 0.01, desired) == 1e-3  # in between: unchanged
    assert device_rule(1e-3, 0.0, desired) == 1e-3  # unchanged policy: unchanged
    assert device_rule(1.2e-5, 0.05, desired) == 1e-5  # 8e-6 clamped up
    assert device_rule(8e-3, 0.001, desired) == 1e-2  # 1.2e-2 clamped down


def test_gaussian_kl_by_hand():
    # one dim: KL(N(0,1) || N(1,2)) = log 2 + (1 + 1) / (2 * 4) - 0.5 = log 2 - 0.25
    kl = gaussian_kl(
        torch.tensor([[0.0]]), torch.tensor([[1.0]]), torch.tensor([[1.0]]), torch.tensor([[2.0]])
    )
    assert kl.item() == pytest.approx(math.log(2.0) - 0.25)
    same = gaussian_kl(torch.zeros(3, 2), torch.ones(3, 2), torch.zeros(3, 2), torch.ones(3, 2))
    assert torch.equal(same, torch.zeros(3))


def _cfg(method="slr") -> AlgorithmConfig:
    return AlgorithmConfig(
        method=method,
        network=SMALL,
        ppo=PPOConfig(num_steps_per_env=STEPS, num_mini_batches=2, num_learning_epochs=2),
        slr=SLRConfig(),
    )


def _fill(ppo: PPO, storage: RolloutStorage, seed: int = 0) -> None:
    """A random rollout through the policy, with one termination and one time-out per step,
    collected under inference mode as the runner does."""
    g = torch.Generator().manual_seed(seed)
    with torch.inference_mode():
        obs = torch.randn(ENVS, OBS, generator=g)
        history = torch.randn(ENVS, HIST, OBS, generator=g)
        for t in range(STEPS):
            step = ppo.policy.act(obs, history)
            storage.add_policy_step(
                obs, history, step.actions, step.log_prob, step.value, step.mean, step.std
            )
            obs = torch.randn(ENVS, OBS, generator=g)
            history = torch.cat((history[:, 1:], obs[:, None]), dim=1)
            dones = torch.zeros(ENVS, dtype=torch.bool)
            time_outs = torch.zeros(ENVS, dtype=torch.bool)
            dones[t % ENVS] = True
            dones[(t + 3) % ENVS] = time_outs[(t + 3) % ENVS] = True
            storage.add_env_step(torch.randn(ENVS, generator=g), dones, time_outs, history)
        ppo.compute_returns(storage, obs, history)


def _trained(method="slr", seed=0):
    torch.manual_seed(seed)
    cfg = _cfg(method)
    ppo = build_algorithm(cfg, SHAPES)
    storage = build_storage(cfg, ENVS, SHAPES)
    _fill(ppo, storage, seed)
    before = {k: v.clone() for k, v in ppo.policy.state_dict().items()}
    logs = ppo.update(storage)
    return ppo, before, logs


@pytest.mark.parametrize("method", ["slr", "ppo"])
def test_update_changes_parameters_and_logs_finite(method):
    ppo, before, logs = _trained(method)
    expected = {"surrogate", "value", "entropy", "kl", "clip_fraction", "lr"}
    if method == "slr":
        expected |= {
            "slr/triplet",
            "slr/positive_distance",
            "slr/negative_distance",
            "slr/valid_fraction",
        }
    assert set(logs) == expected
    assert all(math.isfinite(v) for v in logs.values())
    after = ppo.policy.state_dict()
    for name in ("actor.0.weight", "critic.0.weight", "log_std"):
        assert not torch.equal(before[name], after[name]), name
    if method == "slr":
        for name in ("blocks.slr.encoder.0.weight", "blocks.slr.transition.0.weight"):
            assert not torch.equal(before[name], after[name]), name
    assert 1e-5 <= logs["lr"] <= 1e-2


@pytest.mark.parametrize("method", ["slr", "ppo"])
def test_a_critic_warmup_step_moves_the_critic_alone_and_lowers_its_loss(method):
    torch.manual_seed(0)
    cfg = _cfg(method)
    ppo = build_algorithm(cfg, SHAPES)
    storage = build_storage(cfg, ENVS, SHAPES)
    _fill(ppo, storage)
    before = {k: v.clone() for k, v in ppo.policy.state_dict().items()}
    batch = storage.gather(torch.arange(ENVS * STEPS))
    first = float(ppo._value_loss(ppo.policy.value(batch.obs, batch.history), batch))
    logs = ppo.update(storage, critic_only=True)
    assert set(logs) == {"value", "lr"} and logs["lr"] == pytest.approx(cfg.ppo.learning_rate)
    after = ppo.policy.state_dict()
    for name, value in before.items():
        moved = not torch.equal(value, after[name])
        assert moved == name.startswith("critic."), name
    assert not any(ppo.optimizer.state[p] for p in ppo.policy.actor.parameters())  # no Adam moments yet
    # the value loss on the same samples (returns fixed) went down
    assert float(ppo._value_loss(ppo.policy.value(batch.obs, batch.history), batch)) < first


@pytest.mark.parametrize("lr", [1e-3, 1.2e-5, 8e-3])
@pytest.mark.parametrize("kl", [0.05, 0.001, 0.01, 0.0, 0.02, 0.005, 0.0025])
def test_device_learning_rate_rule_matches_the_host_rule(lr, kl):
    # the in-place tensor rule the optimiser reads must take the same branch and clamp as rsl_rl's
    t = torch.tensor(lr, dtype=torch.float32)
    out = adaptive_learning_rate_(t, torch.tensor(kl), 0.01)
    assert out is t
    assert float(t) == pytest.approx(adaptive_learning_rate(lr, kl, 0.01), rel=1e-6)


def test_adaptive_groups_read_the_learning_rate_tensor():
    ppo, _, logs = _trained()
    lr = ppo.optimizer.param_groups[0]["lr"]
    assert isinstance(lr, torch.Tensor) and lr.data_ptr() == ppo._lr.data_ptr()
    assert float(lr) == pytest.approx(logs["lr"])


def test_optimizer_holds_every_parameter_once():
    ppo, _, _ = _trained()
    params = [p for group in ppo.optimizer.param_groups for p in group["params"]]
    assert len(params) == len(list(ppo.policy.parameters())) == len({id(p) for p in params})


def test_state_round_trip_through_a_file(tmp_path):
    from slr_warp.runners.checkpoint import write_atomic

    ppo, _, _ = _trained(seed=0)
    ppo.learning_rate = 3.3e-4  # make the learning rate distinctive
    write_atomic(tmp_path / "model.pt", ppo.state_dict())
    torch.manual_seed(123)
    fresh = build_algorithm(_cfg(), SHAPES)
    assert not torch.equal(fresh.policy.blocks["slr"].encoder[0].weight, ppo.policy.blocks["slr"].encoder[0].weight)
    fresh.load_state_dict(torch.load(tmp_path / "model.pt", weights_only=True))
    assert fresh.learning_rate == pytest.approx(3.3e-4)
    assert all(float(g["lr"]) == pytest.approx(3.3e-4) for g in fresh.optimizer.param_groups)
    for (name, a), b in zip(
        ppo.policy.state_dict().items(), fresh.policy.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b), name
    saved, loaded = ppo.optimizer.state_dict()["state"], fresh.optimizer.state_dict()["state"]
    assert saved.keys() == loaded.keys()
    for key in saved:
        assert saved[key]["step"] == loaded[key]["step"]
        assert torch.equal(saved[key]["exp_avg"], loaded[key]["exp_avg"])
        assert torch.equal(saved[key]["exp_avg_sq"], loaded[key]["exp_avg_sq"])


def test_seeded_update_is_reproducible():
    first, _, logs_a = _trained(seed=3)
    second, _, logs_b = _trained(seed=3)
    assert logs_a == logs_b
    for a, b in zip(
        first.policy.state_dict().values(), second.policy.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b)


class _CountingExtension:
    """A minimal extension with its own parameter, to check the plug-in protocol."""

    def __init__(self):
        self.weight = torch.nn.Parameter(torch.tensor(2.0))
        self.calls = 0

    def parameters(self):
        return [self.weight]

    def loss(self, batch, policy):
        self.calls += 1
        loss = self.weight.square() * batch.obs.square().mean()
        return loss, {"penalty": loss.detach(), "constant": 1.0}

    def state_dict(self):
        return {"calls": self.calls}

    def load_state_dict(self, state):
        self.calls = state["calls"]


def test_custom_extension_plugs_in():
    torch.manual_seed(0)
    cfg = _cfg("ppo")
    ext = _CountingExtension()
    ppo = build_algorithm(cfg, SHAPES)
    ppo = PPO(ppo.policy, cfg.ppo, {"toy": ext})
    storage = build_storage(cfg, ENVS, SHAPES)
    _fill(ppo, storage)
    logs = ppo.update(storage)
    assert ext.calls == 4 and logs["toy/constant"] == 1.0 and logs["toy/penalty"] > 0.0
    assert ext.weight.item() < 2.0  # the shared optimiser stepped the extension's parameter
    assert ppo.state_dict()["extensions"] == {"toy": {"calls": 4}}
    assert storage.step == 0  # update clears the rollout


class _FixedEvaluation(torch.nn.Module):
    """A policy whose ``evaluate`` returns fixed log-probs, values and entropies, so that the
    ratio and every loss term are known numbers."""

    def __init__(self, log_prob, value, entropy, mean, std):
        super().__init__()
        self.bias = torch.nn.Parameter(torch.zeros(()))  # something for the optimiser to step
        self.fixed = (log_prob, value, entropy, mean, std)

    def evaluate(self, obs, history, actions, privileged=None):
        from slr_warp.algorithms.networks import PolicyEvaluation

        log_prob, value, entropy, mean, std = self.fixed
        return PolicyEvaluation(log_prob + self.bias, entropy + 0 * self.bias, value + self.bias, mean, std)


def _batch(advantages, old_values, returns, old_log_prob, mean, std):
    from slr_warp.algorithms.storage import Batch

    b = len(advantages)
    zeros = torch.zeros(b)
    return Batch(obs=torch.zeros(b, OBS), history=None, next_history=None, actions=torch.zeros(b, ACT),
                 old_log_prob=old_log_prob, old_values=old_values, old_mean=mean, old_std=std,
                 returns=returns, advantages=advantages, rewards=zeros, dones=zeros, time_outs=zeros)


def test_ppo_loss_by_hand():
    # ratios 1.5, 0.5, 1.0 with advantages +1, -2, +0.5 and clip 0.2:
    # surrogate = mean(max(-A r, -A clip(r))) = mean(-1.2, 1.6, -0.5) = -0.1 / 3
    # values 0.5, 0.1, -0.3 from old values 0 towards returns 1, 1, -1 (clipped to +-0.2):
    # value loss = mean(max(0.25, 0.64), max(0.81, 0.81), max(0.49, 0.64)) = 2.09 / 3
    cfg = _cfg("ppo")
    ppo = build_algorithm(cfg, SHAPES)
    mean, std = torch.zeros(3, ACT), torch.ones(3, ACT)
    old_log_prob = torch.tensor([-1.0, -2.0, -0.5])
    log_prob = old_log_prob + torch.log(torch.tensor([1.5, 0.5, 1.0]))
    ppo.policy = _FixedEvaluation(log_prob, torch.tensor([0.5, 0.1, -0.3]), torch.tensor([1.0, 2.0, 3.0]), mean, std)
    batch = _batch(torch.tensor([1.0, -2.0, 0.5]), torch.zeros(3), torch.tensor([1.0, 1.0, -1.0]),
                   old_log_prob, mean, std)
    loss, logs = ppo._ppo_loss(batch)
    p = cfg.ppo
    assert p.clip_param == 0.2 and p.use_clipped_value_loss
    assert logs["surrogate"].item() == pytest.approx(-0.1 / 3, abs=1e-6)
    assert logs["value"].item() == pytest.approx(2.09 / 3, abs=1e-6)
    assert logs["entropy"].item() == pytest.approx(2.0)
    assert logs["clip_fraction"].item() == pytest.approx(2 / 3)
    assert logs["kl"].item() == pytest.approx(0.0)
    assert loss.item() == pytest.approx(-0.1 / 3 + p.value_loss_coef * 2.09 / 3 - p.entropy_coef * 2.0, abs=1e-6)


@pytest.mark.parametrize("mode", ["batch", "minibatch", "none"])
def test_minibatch_step_normalises_advantages(mode):
    import dataclasses

    cfg = _cfg("ppo")
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, advantage_normalization=mode))
    ppo = build_algorithm(cfg, SHAPES)
    seen = []
    real = ppo._ppo_loss

    def recording(batch):
        seen.append(batch.advantages.clone())
        return real(batch)

    ppo._ppo_loss = recording
    adv = torch.tensor([1.0, 2.0, 6.0])
    ppo.minibatch_step(_batch(adv, torch.zeros(3), torch.zeros(3), torch.zeros(3), torch.zeros(3, ACT),
                              torch.ones(3, ACT)), torch.tensor(2.0), torch.tensor(4.0))
    expected = {"batch": (adv - 2.0) / 4.0,  # the rollout's statistics, passed in
                "minibatch": (adv - 3.0) / math.sqrt(7.0),  # this batch's: mean 3, unbiased var 7
                "none": adv}[mode]
    torch.testing.assert_close(seen[0], expected, atol=1e-6, rtol=0)


def test_one_minibatch_step_descends_the_loss_it_was_given():
    # Adam's first step moves every parameter by -lr * g / (|g| + eps): against the sign of the
    # gradient autograd gives for the PPO loss (checked by hand above), and the loss goes down
    import dataclasses

    torch.manual_seed(0)
    cfg = _cfg("ppo")
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, schedule="fixed", learning_rate=1e-5,
                                                          num_mini_batches=1, num_learning_epochs=1))
    ppo = build_algorithm(cfg, SHAPES)
    storage = build_storage(cfg, ENVS, SHAPES)
    _fill(ppo, storage)
    batch = storage.gather(torch.arange(ENVS * STEPS))
    adv_mean, adv_std = ppo.advantage_statistics(storage)
    normalised = dataclasses.replace(batch, advantages=(batch.advantages - adv_mean) / (adv_std + 1e-8))

    def loss():
        return ppo._ppo_loss(normalised)[0]

    params = [p for p in ppo.policy.parameters() if p.requires_grad]
    grads = torch.autograd.grad(loss(), params, allow_unused=True)
    before = [p.detach().clone() for p in params]
    with torch.no_grad():
        start = loss().item()
    ppo.minibatch_step(batch, adv_mean, adv_std)
    with torch.no_grad():
        assert loss().item() < start
    moved = 0
    for p, p0, g in zip(params, before, grads):
        if g is None:
            continue
        big = g.abs() > 1e-4  # where eps (1e-8) is negligible next to |g|
        # float32 parameters near 1 resolve a 1e-5 step to ~1%
        torch.testing.assert_close((p - p0)[big], -1e-5 * torch.sign(g[big]), rtol=2e-2, atol=0.0)
        moved += int(big.sum())
    assert moved > 100


@pytest.mark.parametrize("method", ["him", "slr_explicit", "slr"])
def test_optimiser_state_follows_its_parameters_by_name(method):
    from torch import nn

    torch.manual_seed(0)
    ppo = build_algorithm(_cfg(method), SHAPES)
    for p in ppo.policy.parameters():  # one Adam step on made-up gradients: every parameter gets moments
        p.grad = torch.randn_like(p)
    ppo.optimizer.step()
    moments = {name: ppo.optimizer.state[p]["exp_avg"].clone() for name, p in ppo.policy.named_parameters()}
    state = ppo.state_dict()
    fresh = build_algorithm(_cfg(method), SHAPES)
    fresh.load_state_dict(state)
    for name, p in fresh.policy.named_parameters():
        assert torch.equal(fresh.optimizer.state[p]["exp_avg"], moments[name]), name
    # a state written before the names were saved numbers the parameters in the modules' own order
    order = [name for name, _ in nn.Module.named_parameters(ppo.policy)]
    groups = state["optimizer_parameters"]
    index = {name: i for i, name in enumerate(n for g in groups for n in g)}
    legacy_groups = [sorted(g, key=order.index) for g in groups]
    flat = [n for g in legacy_groups for n in g]
    legacy = dict(state)
    del legacy["optimizer_parameters"]
    legacy["optimizer"] = {**state["optimizer"],
                           "state": {i: state["optimizer"]["state"][index[n]] for i, n in enumerate(flat)}}
    again = build_algorithm(_cfg(method), SHAPES)
    again.load_state_dict(legacy)
    for name, p in again.policy.named_parameters():
        assert torch.equal(again.optimizer.state[p]["exp_avg"], moments[name]), name


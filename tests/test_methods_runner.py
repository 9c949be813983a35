"""Every method trains a few iterations through OnPolicyRunner on a tiny CPU env."""

import json
import math

import pytest
import torch
from rich.console import Console

from slr_warp.algorithms.methods.spec import MethodSpec
from slr_warp.envs.factory import make_env
from slr_warp.runners.config import ALGORITHMS, from_dict, to_dict, to_json, train_config
from slr_warp.runners.on_policy_runner import OnPolicyRunner

LOSS_KEYS = {
    "implicit": ("implicit/student", "implicit/regularization"),
    "explicit": ("explicit/mse",),
    "slr_explicit": ("slr/triplet", "explicit/mse"),
    "slr_implicit": ("slr/triplet", "implicit/student", "implicit/regularization"),
    "him": ("him/velocity", "him/swap"),
}


def small_config(algo, **env_options):
    cfg = train_config(algo, num_envs=4, seed=7, terrain="plane")
    cfg.algorithm.ppo.num_steps_per_env = 8
    cfg.runner.save_interval = 1
    for key, value in env_options.items():
        setattr(cfg.env, key, value)
    return cfg


def make_runner(cfg, log_dir):
    torch.manual_seed(cfg.seed)
    return OnPolicyRunner(make_env(cfg, "cpu"), cfg, log_dir, console=Console(quiet=True))


def test_every_method_is_registered():
    assert set(ALGORITHMS) == {
        "ppo", "slr", "slr-released", "implicit", "explicit", "explicit-velocity", "slr_explicit", "slr_implicit",
        "him",
    }
    for name, build in ALGORITHMS.items():
        assert build().method == name.replace("-released", "").replace("-velocity", "")


def test_baselines_default_to_the_papers_inputs():
    # the paper's explicit method estimates e_t alone; the velocity variant is a named option
    assert ALGORITHMS["explicit"]().explicit.targets == ("privileged",)
    assert ALGORITHMS["slr_explicit"]().explicit.targets == ("privileged",)
    assert ALGORITHMS["explicit-velocity"]().explicit.targets == ("base_lin_vel", "privileged")
    # HIM's released configs give the critic the height scan; the env then measures it
    him = train_config("him", num_envs=4)
    assert him.algorithm.privileged.critic_height_scan and him.env.height_scan
    assert not train_config("slr", num_envs=4).env.height_scan


def test_every_config_round_trips_through_json():
    for algo in ALGORITHMS:
        cfg = train_config(algo, num_envs=4)
        again = from_dict(json.loads(to_json(cfg)))
        assert again.algorithm == cfg.algorithm, algo  # tuples stay tuples, None stays None
        assert to_dict(again) == to_dict(cfg)


class _SpySpec(MethodSpec):
    """Records a copy of every extras dict the runner reads from the env."""

    def read_extras(self, env):
        extras = super().read_extras(env)
        object.__getattribute__(self, "seen").append({k: v.clone() for k, v in extras.items()})
        return extras


@pytest.mark.parametrize("algo", sorted(LOSS_KEYS))
def test_method_trains_through_the_runner(tmp_path, algo):
    cfg = small_config(algo)
    runner = make_runner(cfg, tmp_path / algo)
    spy = _SpySpec(runner.spec.name, runner.spec.uses_history, runner.spec.extra_fields)
    object.__setattr__(spy, "seen", [])
    runner.spec = spy
    history = runner.learn(2)
    for scalars in history:
        for key in ("loss/surrogate", "loss/value", *(f"loss/{k}" for k in LOSS_KEYS[algo])):
            assert key in scalars and math.isfinite(scalars[key]), key
    # the stored extras are the env's values for the state each action was taken in
    spy.seen.clear()
    runner.collect()
    steps = cfg.algorithm.ppo.num_steps_per_env
    assert len(spy.seen) == steps + 1  # one read per step, one to bootstrap V(s_T)
    for name, stored in runner.storage.extras.items():
        expected = torch.stack([seen[name] for seen in spy.seen[:steps]])
        torch.testing.assert_close(stored, expected.to(stored.dtype), msg=name)
    assert (tmp_path / algo / "model_2.pt").is_file()


def test_him_resumes_exactly_with_its_estimator_optimizer(tmp_path):
    cfg = small_config("him")
    runner = make_runner(cfg, tmp_path / "run")
    history = runner.learn(2)
    resumed = make_runner(cfg, tmp_path / "resumed")
    torch.manual_seed(4321)
    resumed.load(tmp_path / "run" / "model_1.pt")
    again = resumed.learn(1)
    assert len(resumed.alg.optimizer.param_groups) == 2
    for key, value in history[1].items():
        if key.startswith("loss/"):
            assert again[0][key] == pytest.approx(value, rel=1e-4, abs=1e-6), key


def test_checkpoint_loads_for_evaluation_and_export_ignores_privileged_state(tmp_path):
    from slr_warp.evaluation.loading import load_actor
    from slr_warp.export import DeployablePolicy

    cfg = small_config("slr_implicit")
    runner = make_runner(cfg, tmp_path / "run")
    runner.learn(1)
    env, policy = runner.env, runner.alg.policy
    actor = load_actor(tmp_path / "run" / "model_1.pt")
    assert actor.method == "slr_implicit"
    obs, hist = env.obs_t.clone(), env.history_t.clone()
    with torch.no_grad():
        expected = policy.act_inference(obs, hist)
        torch.testing.assert_close(actor.act(obs, hist), expected)
        deployed = DeployablePolicy.from_env_config(policy, cfg.env, raw_actions=True)
        before = deployed(env.history_t)
        teacher_before = policy.act(obs, hist, runner.spec.read_extras(env)).mean
        env.privileged_t.copy_(torch.randn_like(env.privileged_t) * 3.0)  # other friction, feet, ...
        env.base_lin_vel_t.copy_(torch.randn_like(env.base_lin_vel_t))
        torch.testing.assert_close(deployed(env.history_t), before)
        torch.testing.assert_close(before, expected)
        # the training path does read e_t: the invariance above is not vacuous
        assert not torch.allclose(policy.act(obs, hist, runner.spec.read_extras(env)).mean, teacher_before)


def test_him_critic_with_height_scan(tmp_path):
    cfg = small_config("him", height_scan=False)  # HIM's default critic reads the scan: the env must measure it
    with pytest.raises(ValueError, match="height_scan"):
        make_runner(cfg, tmp_path / "no_scan")
    cfg = small_config("him")
    runner = make_runner(cfg, tmp_path / "scan")
    assert runner.storage.extras["height_scan"].shape[-1] == 187
    # on a plane at z = 0 every scan point reads ground minus base height: -base_z, the same for
    # all 187 points; the first stored row is the scan of the state the policy first acted in
    base_z = runner.env.base_pos_t[:, 2].clone()
    runner.collect()
    stored = runner.storage.extras["height_scan"]
    torch.testing.assert_close(stored[0], (-base_z)[:, None].expand(-1, 187), atol=1e-5, rtol=0.0)
    torch.testing.assert_close(stored, stored[..., :1].expand_as(stored), atol=1e-5, rtol=0.0)
    assert stored.max() < -0.05 and stored.min() > -0.6  # a Go2 base, standing or falling, above the floor
    assert not torch.equal(stored[0], stored[-1])  # read anew every step
    runner.storage.clear()
    history = runner.learn(1)
    assert math.isfinite(history[0]["loss/value"])

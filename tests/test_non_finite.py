"""Non-finite learning never reaches the weights or a checkpoint; stop signals end at an iteration boundary."""

import os
import signal

import pytest
import torch

from slr_warp.signals import interrupt_on_stop_signals
from slr_warp.runners.non_finite import NonFiniteTraining, non_finite_entries
from test_runner import make_runner, small_config


def _weights(runner):
    return {k: v.clone() for k, v in runner.alg.policy.state_dict().items()}


def test_an_overflowing_reward_is_rolled_back_and_stops_the_run_without_a_nan_checkpoint(tmp_path, monkeypatch):
    import slr_warp.envs.go2_env as go2_env

    monkeypatch.setattr(go2_env, "validate", lambda cfg: None)  # past the config's check, as an overflow inside
    cfg = small_config("slr")
    cfg.env.rewards.tracking_lin_vel = 1e39  # finite as a Python float, inf once in float32
    runner = make_runner(cfg, tmp_path / "run")
    before = _weights(runner)
    with pytest.raises(NonFiniteTraining, match="3 learning phases in a row"):
        runner.learn(10)
    after = _weights(runner)
    assert before.keys() == after.keys() and all(torch.equal(before[k], after[k]) for k in before)
    assert runner.guard.skipped == 3 and runner.iteration == 2  # two skipped iterations logged, the third raised
    for state in runner.alg.optimizer.state.values():  # Adam's moments of the rolled-back first step: fresh
        for value in state.values():
            assert bool(torch.isfinite(value).all()) and float(value.abs().sum()) == 0.0
    for path in (tmp_path / "run").glob("model_*.pt"):
        saved = torch.load(path, weights_only=True)
        assert non_finite_entries(saved["algorithm"]) == [], path
        assert all(torch.equal(saved["algorithm"]["model"][k], before[k]) for k in before)


def test_a_good_update_after_a_bad_one_is_kept(tmp_path):
    cfg = small_config("ppo")
    runner = make_runner(cfg, tmp_path / "run")
    runner.learn(1)
    kept = _weights(runner)
    runner.guard.snapshot()
    with torch.no_grad():
        next(runner.alg.policy.parameters()).fill_(float("nan"))  # as a diverged update would leave it
    assert runner.guard.check({"value": 0.1}) is False and runner.guard.in_a_row == 1
    assert all(torch.equal(kept[k], v) for k, v in _weights(runner).items())
    history = runner.learn(1)
    assert runner.guard.in_a_row == 0 and history[-1]["train/skipped_updates"] == 1.0
    assert not all(torch.equal(kept[k], v) for k, v in _weights(runner).items())  # it learnt


def test_a_checkpoint_with_non_finite_weights_is_refused(tmp_path):
    runner = make_runner(small_config("ppo"), tmp_path / "run")
    with torch.no_grad():
        next(runner.alg.policy.parameters())[0] = float("inf")
    with pytest.raises(NonFiniteTraining, match="not writing"):
        runner.save(tmp_path / "run" / "model_0.pt")
    assert not (tmp_path / "run" / "model_0.pt").exists()
    assert non_finite_entries({"a": [torch.zeros(2), {"b": torch.tensor([1.0, float("nan")])}], "c": 2.0}) == ["a.1.b"]


def test_a_stop_signal_ends_training_at_the_iteration_boundary_with_the_boundary_state(tmp_path):
    cfg = small_config("ppo")
    runner = make_runner(cfg, tmp_path / "run")
    signalled = []

    def signal_once(r, scalars):  # the signal arrives in the middle of iteration 2's rollout
        if r.iteration == 1 and not signalled:
            original = r.env.step

            def step(actions):
                if not signalled:
                    signalled.append(True)
                    os.kill(os.getpid(), signal.SIGTERM)
                return original(actions)

            r.env.step = step
        return False

    with interrupt_on_stop_signals(defer=True) as stop:
        history = runner.learn(10, after_iteration=signal_once, stop=stop)
    assert stop.exit_code == 143 and len(history) == 2 and runner.iteration == 2  # iteration 2 was finished
    saved = torch.load(tmp_path / "run" / "model_2.pt", weights_only=True)
    assert saved["iteration"] == 2
    assert all(torch.equal(saved["algorithm"]["model"][k], v) for k, v in _weights(runner).items())
    # the same two iterations without a signal: the stop changed nothing of the state
    plain = make_runner(cfg, tmp_path / "plain")
    plain.learn(2)
    assert all(torch.equal(v, _weights(plain)[k]) for k, v in _weights(runner).items())


def test_a_second_signal_stops_at_once_without_writing(tmp_path):
    runner = make_runner(small_config("ppo"), tmp_path / "run")
    count = []
    original = runner.env.step

    def step(actions):
        count.append(1)
        if len(count) in (3, 5):  # two signals inside iteration 1
            os.kill(os.getpid(), signal.SIGINT)
        return original(actions)

    runner.env.step = step
    with interrupt_on_stop_signals(defer=True) as stop:
        runner.learn(10, stop=stop)
    assert stop.exit_code == 130 and runner.iteration == 0
    assert not list((tmp_path / "run").glob("model_*.pt"))


@pytest.mark.parametrize("setting, told", [
    ("env.rewards.tracking_lin_vel=1e39", "env.rewards.tracking_lin_vel = 1e+39 is not a finite float32"),
    ("algorithm.ppo.gamma=5", "algorithm.ppo.gamma (the discount) must be in (0, 1], got 5.0"),
    ("algorithm.ppo.lam=-3", "algorithm.ppo.lam (the GAE lambda) must be in (0, 1]"),
    ("algorithm.ppo.clip_param=-1", "algorithm.ppo.clip_param (the PPO clip) must be > 0"),
    ("algorithm.ppo.max_grad_norm=0", "algorithm.ppo.max_grad_norm (the gradient-norm clip"),
    ("env.observations.clip=-1", "env.observations.clip (the observation clip) must be > 0"),
    ("env.rewards.tracking_sigma=0", "env.rewards.tracking_sigma (shaping scale sigma of both tracking terms [m^2/s^2 resp. rad^2/s^2]) must be > 0"),
])
def test_values_that_would_spoil_a_run_are_refused_before_it_starts(tmp_path, capsys, setting, told):
    from slr_warp.cli.train import main as train_main

    run = tmp_path / "run"
    code = train_main(["--device", "cpu", "--num-envs", "4", "--terrain", "plane", "--log-dir", str(run),
                       "--set", setting])
    err = capsys.readouterr().err
    assert code == 2 and told in err and len(err.strip().splitlines()) == 1, err
    assert not run.exists()


def test_an_env_count_beyond_the_memory_is_refused_before_anything_is_built(tmp_path, capsys, monkeypatch):
    import slr_warp.envs.factory as factory
    from slr_warp.cli.train import main as train_main

    def no_env(*args, **kwargs):
        raise AssertionError("the env was built before the memory was checked")

    monkeypatch.setattr(factory, "make_env", no_env)
    code = train_main(["--device", "cpu", "--num-envs", "10000000", "--log-dir", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2 and "10000000 envs (--num-envs) with env.observations.history_length 10 need at least" in err
    assert "lower --num-envs" in err and len(err.strip().splitlines()) == 1 and not (tmp_path / "run").exists()


def test_the_training_command_ends_with_one_line_when_learning_stays_non_finite(tmp_path, capsys, monkeypatch):
    from slr_warp.cli.train import main as train_main
    from slr_warp.runners import config as run_config

    monkeypatch.setattr(run_config, "config_problems", lambda cfg, names=None: [])  # let a bad value through, as a
    # float32 overflow inside would
    code = train_main(["--device", "cpu", "--num-envs", "4", "--terrain", "plane", "--algo", "ppo",
                       "--log-dir", str(tmp_path / "run"), "--set", "algorithm.ppo.num_steps_per_env=8",
                       "algorithm.ppo.gamma=1e30", "--save-interval", "1"])
    err = capsys.readouterr().err
    assert code == 1 and "3 learning phases in a row" in err and len(err.strip().splitlines()) == 1
    for path in (tmp_path / "run").glob("model_*.pt"):
        assert non_finite_entries(torch.load(path, weights_only=True)["algorithm"]) == []

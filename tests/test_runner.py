"""A few CPU training iterations: TensorBoard events, checkpoints, exact resume, CLI errors."""

import json
import re
import sys

import pytest
import torch

from slr_warp.cli.train import main as train_main
from slr_warp.envs.factory import make_env
from slr_warp.runners import checkpoint as ckpt
from slr_warp.runners.config import from_dict, to_dict, train_config
from slr_warp.runners.on_policy_runner import OnPolicyRunner


def small_config(algo="slr"):
    cfg = train_config(algo, num_envs=4, seed=7)
    cfg.algorithm.ppo.num_steps_per_env = 8
    cfg.runner.save_interval = 1
    return cfg


def make_runner(cfg, log_dir):
    torch.manual_seed(cfg.seed)
    return OnPolicyRunner(make_env(cfg, "cpu"), cfg, log_dir)


def one_iteration_checkpoint(log_dir, algo):
    """``model_1.pt`` of a 1-iteration ``small_config(algo)`` run on a plane, written into ``log_dir``."""
    cfg = small_config(algo)
    cfg.terrain = "plane"
    make_runner(cfg, log_dir).learn(1)
    return log_dir / "model_1.pt"


def test_config_round_trips_through_json():
    cfg = small_config()
    again = from_dict(json.loads(json.dumps(to_dict(cfg))))
    assert to_dict(again) == to_dict(cfg)
    assert again.env.commands.lin_vel_x == cfg.env.commands.lin_vel_x  # tuples stay tuples


@pytest.mark.parametrize("algo", ["slr", "ppo"])
def test_training_writes_events_and_checkpoints_and_resumes_exactly(tmp_path, algo):
    cfg = small_config(algo)
    run = tmp_path / "run"
    runner = make_runner(cfg, run)
    history = runner.learn(2)
    assert len(history) == 2
    for scalars in history:
        for key in ("loss/surrogate", "loss/value", "loss/entropy", "train/learning_rate", "perf/env_steps_per_s"):
            assert key in scalars and scalars[key] == scalars[key]  # present and not NaN
        assert scalars["curriculum/max_command_x"] == pytest.approx(0.5)  # 16 steps: no check step yet
    slr_keys = {f"loss/slr/{k}" for k in ("triplet", "positive_distance", "negative_distance", "valid_fraction")}
    assert (slr_keys <= set(history[0])) == (algo == "slr")
    assert not any(k.startswith("loss/slr/") for k in history[0]) or algo == "slr"
    assert list(run.glob("events.out.tfevents.*")), "TensorBoard events must be written"
    assert (run / "model_1.pt").is_file() and (run / "model_2.pt").is_file()
    saved = json.loads((run / "config.json").read_text())
    assert saved["algo"] == algo and saved["env"]["num_envs"] == 4
    assert not list(run.glob("*.tmp")), "no temporary files left behind"

    resumed = make_runner(cfg, tmp_path / "resumed")
    torch.manual_seed(12345)  # resuming restores the RNG: the seed here must not matter
    resumed.load(run / "model_1.pt")
    assert resumed.iteration == 1
    again = resumed.learn(1)
    assert resumed.iteration == 2
    for key, value in history[1].items():
        if key.startswith("loss/"):
            assert again[0][key] == pytest.approx(value, rel=1e-4, abs=1e-6), key


def test_a_critic_warmup_keeps_the_policy_then_starts_its_updates_at_the_smallest_rate(tmp_path):
    cfg = small_config()
    cfg.terrain = "plane"
    cfg.runner.critic_warmup_iterations = 2
    runner = make_runner(cfg, tmp_path / "run")
    start = {k: v.clone() for k, v in runner.alg.policy.state_dict().items()}
    history = runner.learn(2)
    after = runner.alg.policy.state_dict()
    assert all(torch.equal(v, after[k]) == (not k.startswith("critic.")) for k, v in start.items())
    assert [h["train/critic_warmup"] for h in history] == [1.0, 1.0]
    assert [h["train/learning_rate"] for h in history] == pytest.approx([cfg.algorithm.ppo.learning_rate] * 2)
    rates = []
    update = runner.alg.update
    runner.alg.update = lambda *a, **k: rates.append(runner.alg.learning_rate) or update(*a, **k)
    third = runner.learn(1)[0]
    assert third["train/critic_warmup"] == 0.0 and "loss/surrogate" in third
    assert not torch.equal(start["actor.0.weight"], runner.alg.policy.state_dict()["actor.0.weight"])
    assert rates == pytest.approx([cfg.algorithm.ppo.lr_min])  # the policy's first update starts at lr_min


def test_episode_statistics_continue_across_a_resume(tmp_path):
    cfg = small_config("ppo")
    cfg.terrain = "plane"
    cfg.env.episode_length_s = 0.3  # 15-step episodes: several end in every 8-step iteration
    whole = make_runner(cfg, tmp_path / "whole").learn(4)
    make_runner(cfg, tmp_path / "split").learn(2)
    resumed = make_runner(cfg, tmp_path / "resumed")
    resumed.load(tmp_path / "split" / "model_2.pt")
    again = resumed.learn(2)
    for key in ("episode/reward", "episode/length"):
        assert key in whole[2] and key in whole[3]
        assert [h[key] for h in again] == pytest.approx([whole[2][key], whole[3][key]], rel=1e-5), key


def test_resuming_an_older_checkpoint_does_not_overwrite_later_ones(tmp_path, capsys):
    run = tmp_path / "run"
    flags = ["--device", "cpu", "--num-envs", "4", "--terrain", "plane", "--algo", "ppo",
             "--set", "algorithm.ppo.num_steps_per_env=8", "--save-interval", "1"]
    assert train_main([*flags, "--max-iterations", "3", "--log-dir", str(run)]) == 0
    later = (run / "model_3.pt").read_bytes()
    assert train_main([*flags, "--max-iterations", "3", "--resume", str(run / "model_1.pt")]) == 2
    err = capsys.readouterr().err
    assert "holds later checkpoints (model_3.pt)" in err and "--log-dir" in err and len(err.strip().splitlines()) == 1
    assert (run / "model_3.pt").read_bytes() == later
    branch = tmp_path / "branch"
    assert train_main([*flags, "--max-iterations", "3", "--resume", str(run / "model_1.pt"), "--log-dir", str(branch)]) == 0
    assert (branch / "model_3.pt").is_file() and (run / "model_3.pt").read_bytes() == later


@pytest.mark.parametrize("spread", [True, False])
def test_a_fresh_run_starts_the_envs_at_random_episode_steps(tmp_path, spread):
    cfg = small_config("ppo")
    cfg.runner.random_episode_start = spread
    runner = make_runner(cfg, tmp_path / "run")
    runner.learn(1)  # 8 steps of 1000-step episodes
    steps = runner.env.episode_step_t
    if spread:
        assert steps.max() > 8 and len(set(steps.tolist())) > 1
    else:
        assert steps.max() <= 8


def test_checkpoint_from_another_config_is_refused(tmp_path):
    cfg = small_config("slr")
    runner = make_runner(cfg, tmp_path / "a")
    runner.learn(1)
    other = small_config("slr")
    other.algorithm.network.latent_dim = 16
    with pytest.raises(ckpt.CheckpointError, match="latent_dim"):
        ckpt.check_compatible(ckpt.read(tmp_path / "a" / "model_1.pt"), other)


def test_unreadable_checkpoint_is_a_clear_error(tmp_path):
    bad = tmp_path / "model_3.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ckpt.CheckpointError, match="not a torch checkpoint file"):
        ckpt.read(bad)
    with pytest.raises(ckpt.CheckpointError, match="does not exist"):
        ckpt.read(tmp_path / "missing.pt")
    with pytest.raises(ckpt.CheckpointError, match=r"is a folder: pass one of its model_N.pt checkpoints, e\.g\. .*model_3"):
        ckpt.read(tmp_path)
    torch.save(torch.zeros(3), tmp_path / "tensor.pt")
    with pytest.raises(ckpt.CheckpointError, match="holds a Tensor"):
        ckpt.read(tmp_path / "tensor.pt")


def test_damaged_checkpoint_contents_are_a_clear_error(tmp_path):
    cfg = small_config("ppo")
    runner = make_runner(cfg, tmp_path / "a")
    runner.learn(1)
    state = ckpt.read(tmp_path / "a" / "model_1.pt")
    del state["rng"]
    ckpt.write_atomic(tmp_path / "no_rng.pt", state)
    with pytest.raises(ckpt.CheckpointError, match="incomplete or damaged \\(no entry 'rng'\\)"):
        make_runner(cfg, tmp_path / "b").load(tmp_path / "no_rng.pt")
    state = ckpt.read(tmp_path / "a" / "model_1.pt")
    state["config"] = "{not json"
    ckpt.write_atomic(tmp_path / "bad_config.pt", state)
    with pytest.raises(ckpt.CheckpointError, match="saved config is not valid JSON"):
        make_runner(cfg, tmp_path / "c").load(tmp_path / "bad_config.pt")


def test_cli_counts_must_be_positive_and_runs_are_not_overwritten(tmp_path, capsys):
    base = ["--device", "cpu", "--num-envs", "2", "--terrain", "plane"]
    for flag in ("--save-interval", "--max-iterations"):
        assert train_main(base + [flag, "0", "--log-dir", str(tmp_path / "x")]) == 2
        assert f"{flag} must be >= 1, got 0" in capsys.readouterr().err
    run = tmp_path / "run"
    assert train_main(base + ["--max-iterations", "1", "--log-dir", str(run)]) == 0
    before = (run / "model_1.pt").read_bytes()
    assert train_main(base + ["--max-iterations", "1", "--log-dir", str(run), "--algo", "ppo"]) == 2
    assert "already holds a run (config.json, model_1.pt)" in capsys.readouterr().err
    assert (run / "model_1.pt").read_bytes() == before
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert train_main(base + ["--max-iterations", "1", "--log-dir", str(blocker / "run")]) == 2
    assert f"cannot write the run to '{blocker / 'run'}'" in capsys.readouterr().err


def test_stop_signal_interrupts_and_gives_the_shell_exit_code():
    import os
    import signal

    from slr_warp.signals import interrupt_on_stop_signals

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        with interrupt_on_stop_signals() as stop:
            assert stop.exit_code is None
            os.kill(os.getpid(), signal.SIGTERM)  # delivered to this (main) thread at once
            for _ in range(1000):
                pass
    assert stop.exit_code == 128 + signal.SIGTERM == 143
    assert signal.getsignal(signal.SIGTERM) is before  # the previous handler is back


def test_cli_rejects_unknown_flags_and_missing_gpu(capsys):
    with pytest.raises(SystemExit) as exit_info:
        train_main(["--num-env", "4"])
    assert exit_info.value.code == 2
    assert "unrecognized arguments" in capsys.readouterr().err
    if not torch.cuda.is_available():
        assert train_main(["--device", "cuda", "--num-envs", "4"]) == 2
        assert "--device cpu" in capsys.readouterr().err


def test_cli_config_errors_come_before_the_heavy_imports_and_leave_no_run_folder(tmp_path):
    import subprocess

    run = tmp_path / "never"
    script = (
        "import sys; from slr_warp.cli.train import main; "
        f"code = main(['--device', 'cpu', '--set', 'env.no_such_key=1', '--log-dir', {str(run)!r}]); "
        "print(code, 'torch' in sys.modules, 'warp' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.stdout.split() == ["2", "False", "False"], done.stdout + done.stderr
    assert "--set env.no_such_key: no such config key" in done.stderr
    assert not run.exists()
    if not torch.cuda.is_available():  # the device is checked before the run folder is made
        assert train_main(["--device", "cuda", "--log-dir", str(run)]) == 2
        assert not run.exists()


def test_cli_refuses_a_bad_terrain_or_checkpoint_before_building_anything(tmp_path, capsys, monkeypatch):
    import slr_warp.envs.factory as factory
    from slr_warp.runners.config import to_json

    def no_env(*args, **kwargs):
        raise AssertionError("the env was built before the input was checked")

    monkeypatch.setattr(factory, "make_env", no_env)
    other = tmp_path / "other" / "model_5.pt"
    other.parent.mkdir()
    torch.save({"config": to_json(train_config("ppo", num_envs=2))}, other)  # a checkpoint of another method
    run = tmp_path / "run"
    base = ["--device", "cpu", "--num-envs", "2", "--max-iterations", "1"]
    cases = [
        (["--terrain", "moon", "--log-dir", str(run)], "unknown terrain 'moon'"),
        (["--terrain", str(tmp_path / "missing.usda"), "--log-dir", str(run)], "missing.usda: no such scene file"),
        (["--resume", str(run / "model_5.pt")], "does not exist"),  # its folder would be the run folder
        (["--resume", str(other)], "another configuration"),
        (["--set", "algorithm.ppo.num_steps_per_env=0", "--log-dir", str(run)], "num_steps_per_env must be >= 1, got 0"),
        (["--num-envs", "1", "--set", "algorithm.ppo.num_steps_per_env=2", "--log-dir", str(run)],
         "a rollout of 2 samples (--num-envs x algorithm.ppo.num_steps_per_env) cannot fill 4 minibatches"),
    ]
    for argv, message in cases:
        assert train_main(base + argv) == 2, argv
        assert message in capsys.readouterr().err, argv
        assert not run.exists(), argv


def test_algorithm_names_resolve_on_first_use():
    import slr_warp.algorithms as algorithms
    from slr_warp.algorithms import ppo, slr

    assert algorithms.PPO is ppo.PPO and algorithms.triplet_loss_paper is slr.triplet_loss_paper
    assert all(getattr(algorithms, name) is not None for name in algorithms.__all__)
    assert "SLRLoss" in dir(algorithms)
    with pytest.raises(AttributeError, match="has no attribute 'NoSuchName'"):
        algorithms.NoSuchName


def test_cli_resume_with_other_flags_is_refused(tmp_path, capsys):
    run = tmp_path / "cli"
    args = ["--device", "cpu", "--num-envs", "2", "--max-iterations", "1", "--log-dir", str(run)]
    assert train_main(args) == 0
    assert (run / "model_1.pt").is_file()
    code = train_main(["--device", "cpu", "--num-envs", "3", "--max-iterations", "2", "--resume", str(run / "model_1.pt")])
    assert code == 2
    assert "another configuration" in capsys.readouterr().err


def test_cli_randomization_preset_is_saved_and_must_match_on_resume(tmp_path, capsys):
    run = tmp_path / "released"
    args = ["--device", "cpu", "--num-envs", "2", "--max-iterations", "1", "--terrain", "plane", "--log-dir", str(run)]
    assert train_main(args + ["--randomization", "released"]) == 0
    saved = json.loads((run / "config.json").read_text())["env"]["randomization"]
    assert saved["friction_range"] == [0.2, 1.25] and saved["external_force"] is False
    assert saved["trunk_mass"] is False and saved["payload_mass"] == [-1.0, 2.0]
    resume = ["--device", "cpu", "--num-envs", "2", "--max-iterations", "2", "--terrain", "plane",
              "--resume", str(run / "model_1.pt")]
    assert train_main(resume) == 2  # the paper preset is another configuration
    assert "randomization" in capsys.readouterr().err
    assert train_main(resume + ["--randomization", "released"]) == 0
    with pytest.raises(SystemExit):
        train_main(["--randomization", "mild"])
    assert "invalid choice" in capsys.readouterr().err


def test_cli_pd_gains_are_saved_used_and_must_match_on_resume(tmp_path, capsys):
    run = tmp_path / "kp40"
    args = ["--device", "cpu", "--num-envs", "2", "--max-iterations", "1", "--terrain", "plane", "--log-dir", str(run)]
    assert train_main(args + ["--kp", "40", "--kd", "1.0"]) == 0
    saved = json.loads((run / "config.json").read_text())["env"]
    assert saved["kp"] == 40.0 and saved["kd"] == 1.0
    resume = ["--device", "cpu", "--num-envs", "2", "--max-iterations", "2", "--terrain", "plane",
              "--resume", str(run / "model_1.pt")]
    assert train_main(resume) == 2  # the paper's 20 / 0.5 is another configuration
    assert "env.kp" in capsys.readouterr().err
    assert train_main(args + ["--kp", "0"]) == 2
    assert "--kp (N m/rad) must be > 0, got 0.0" in capsys.readouterr().err
    assert train_main(args + ["--kd", "nan"]) == 2
    assert "--kd = nan is not a finite float32" in capsys.readouterr().err
    released = tmp_path / "released_control"
    args = ["--device", "cpu", "--num-envs", "2", "--max-iterations", "1", "--terrain", "plane",
            "--log-dir", str(released), "--control", "released", "--kd", "0.8"]
    assert train_main(args) == 0
    saved = json.loads((released / "config.json").read_text())["env"]
    assert (saved["kp"], saved["kd"], saved["hip_action_scale"], saved["action_filter"]) == (40.0, 0.8, 0.5, 0.2)


def test_keys_added_since_a_checkpoint_count_as_defaults():
    cfg = small_config("slr")
    saved = to_dict(cfg)
    del saved["env"]["height_scan"]  # a config written before the key existed
    state = {"config": json.dumps(saved)}
    ckpt.check_compatible(state, cfg)  # the requested value is the default: compatible
    cfg.env.height_scan = True
    with pytest.raises(ckpt.CheckpointError, match="height_scan"):
        ckpt.check_compatible(state, cfg)


def test_keys_removed_since_a_checkpoint_are_passed_over():
    cfg = small_config("slr")
    saved = to_dict(cfg)
    saved["algorithm"]["privileged"].update(privileged_dim=10, height_scan_dim=187)  # fields of older runs
    ckpt.check_compatible({"config": json.dumps(saved)}, cfg)
    saved["algorithm"]["privileged"]["critic_height_scan"] = True  # a field that still exists still counts
    with pytest.raises(ckpt.CheckpointError, match="critic_height_scan"):
        ckpt.check_compatible({"config": json.dumps(saved)}, cfg)


def test_sigterm_to_a_background_run_writes_a_checkpoint(tmp_path):
    # started the way `nohup train_slr.py &` starts it (SIGINT ignored), stopped the way a batch
    # scheduler stops it (SIGTERM): the run must end cleanly with a checkpoint of where it got to
    import signal
    import subprocess
    import sys
    import time

    run = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "slr_warp.cli.train", "--device", "cpu", "--num-envs", "4", "--terrain", "plane",
         "--max-iterations", "100000", "--save-interval", "1", "--log-dir", str(run)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    try:
        deadline = time.time() + 240
        while not (run / "model_2.pt").exists():  # training is under way
            assert proc.poll() is None and time.time() < deadline, proc.stdout.read() if proc.poll() is not None else "no start"
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, out  # stopped, not finished: the shell sees 143
    stopped = re.search(r"interrupted at iteration (\d+): writing a checkpoint", out)
    assert stopped, out
    assert (run / f"model_{stopped.group(1)}.pt").exists() and int(stopped.group(1)) >= 2
    assert "load on device" not in out and "initialized:" not in out, "Warp's messages are kept for --verbose"


def test_capture_update_flag_trains_like_the_plain_update_on_cpu(tmp_path):
    # on CPU runner.capture_update takes the static-buffer path eagerly: same losses, same weights
    histories, weights = [], []
    for flag in (False, True):
        cfg = small_config("slr")
        cfg.runner.capture_update = flag
        torch.manual_seed(3)
        runner = make_runner(cfg, tmp_path / f"run_{flag}")
        histories.append(runner.learn(2))
        weights.append(runner.alg.policy.state_dict())
    for plain, captured in zip(*histories, strict=True):
        for key, value in plain.items():
            if key.startswith("loss/"):
                assert captured[key] == pytest.approx(value, rel=1e-5, abs=1e-7), key
    for name, value in weights[0].items():
        torch.testing.assert_close(weights[1][name], value, msg=name)


def test_config_differences_are_listed_briefly():
    from slr_warp.runners.config import config_differences

    saved = {"env": {"kp": 20.0, "terrain": {"rows": 10}}, "old": 1}
    asked = {"env": {"kp": 40.0, "terrain": {"rows": 10}}, "new": {"a": 1, "b": [0] * 200}}
    assert config_differences(saved, asked) == [
        "env.kp: 20.0 != 40.0", "new: (missing) != section {a, b}", "old: 1 != (missing)"]
    long = config_differences({"s": "x" * 200}, {"s": "y"})[0]
    assert len(long) < 110 and long.endswith("... != 'y'")

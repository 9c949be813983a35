"""Every command: a stop signal gives "stopped" and the shell's status with nothing half-written, and
memory is checked (networks, history length, rollout storage) before anything is built."""

import os
import signal

import pytest

from test_runner import one_iteration_checkpoint

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return one_iteration_checkpoint(tmp_path_factory.mktemp("run"), "ppo")


def _interrupt(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C, delivered to this process while the work runs
    raise AssertionError("the signal did not stop the command")


def test_train_stopped_while_it_starts_says_so_and_leaves_no_folder(tmp_path, capsys, monkeypatch):
    import slr_warp.envs.factory as factory
    from slr_warp.cli.train import main as train_main

    monkeypatch.setattr(factory, "make_env", _interrupt)  # the first seconds: building the environment
    run = tmp_path / "run"
    assert train_main(["--device", "cpu", "--num-envs", "2", "--terrain", "plane", "--log-dir", str(run)]) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == "train_slr.py: stopped" and "Traceback" not in err
    assert not run.exists()


def test_a_stop_that_a_c_extension_turns_into_another_error_is_a_stop(capsys):
    from slr_warp.signals import run_command

    def body(stop):
        try:
            os.kill(os.getpid(), signal.SIGINT)  # arrives while an extension module initialises
        except KeyboardInterrupt as exc:
            raise ImportError("initialization failed") from exc  # what pybind11 makes of it
        raise AssertionError("the signal did not stop the command")

    def broken(stop):
        raise ImportError("initialization failed")  # no stop came: an error stays an error

    assert run_command(body, "slr-eval") == 130
    assert capsys.readouterr().err.strip() == "slr-eval: stopped"
    with pytest.raises(ImportError):
        run_command(broken, "slr-eval")


def test_compare_stopped_during_its_final_evaluation_writes_no_table(tmp_path, capsys, monkeypatch):
    import slr_warp.evaluation.velocity as velocity
    from slr_warp.cli.compare import main as compare_main

    monkeypatch.setattr(velocity, "evaluate_velocity", _interrupt)
    out = tmp_path / "cmp"
    code = compare_main(["--algos", "ppo", "--seeds", "1", "--iterations", "1", "--num-envs", "2", "--device", "cpu",
                         "--terrain", "plane", "--out", str(out), "--steps-per-env", "8", "--eval-envs", "2"])
    err = capsys.readouterr().err
    assert code == 130 and err.strip().splitlines()[-1] == "slr-compare: stopped"
    assert (out / "ppo_s1" / "model_1.pt").is_file()  # the finished run stays
    assert sorted(p.name for p in out.iterdir()) == ["ppo_s1"]  # no table, plot, staging folder or lock


def test_terrain_and_benchmark_commands_stop_cleanly(tmp_path, capsys, monkeypatch):
    pytest.importorskip("pxr")
    import slr_warp.terrains.generator as generator
    import slr_warp.tools.throughput as throughput
    from slr_warp.terrains.cli import main as terrain_main
    from slr_warp.tools import bench

    monkeypatch.setattr(generator, "generate_terrain", _interrupt)
    assert terrain_main([str(tmp_path / "t" / "scene.usda"), "--preset", "flat"]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "slr-terrain: stopped"
    assert not (tmp_path / "t").exists()
    monkeypatch.setattr(throughput, "bench_one", _interrupt)
    assert bench.main(["--device", "cpu", "--num-envs", "2", "--json", str(tmp_path / "b.json")]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "bench: stopped"
    assert not (tmp_path / "b.json").exists()



def test_precompile_stopped_in_its_warm_up_or_its_compilation_says_so(tmp_path, capsys, monkeypatch):
    import slr_warp.tools.precompile as precompile

    if 90 not in precompile.supported_archs():
        pytest.skip("this Warp build has no NVRTC for sm_90")
    cache = tmp_path / "cache"
    argv = ["--arch", "90", "--terrain", "plane", "--num-envs", "2", "--cache-dir", str(cache)]
    monkeypatch.setattr(precompile, "warm_up", _interrupt)
    assert precompile.main(argv) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "slr-precompile: stopped"
    monkeypatch.setattr(precompile, "warm_up", lambda *a, **k: None)
    monkeypatch.setattr(precompile, "precompile", _interrupt)
    assert precompile.main(argv) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == "slr-precompile: stopped" and "Traceback" not in err

def _one_line(capsys):
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_every_command_that_builds_envs_checks_the_memory_first(checkpoint, tmp_path, capsys, monkeypatch):
    import slr_warp.envs.factory as factory
    import slr_warp.envs.go2_env as go2_env
    from slr_warp.cli.campaign import main as campaign_main
    from slr_warp.cli.compare import main as compare_main
    from slr_warp.cli.evaluate import main as eval_main
    from slr_warp.cli.train import main as train_main

    def no_env(*args, **kwargs):
        raise AssertionError("an env was built before the memory was checked")

    monkeypatch.setattr(factory, "make_env", no_env)
    monkeypatch.setattr(go2_env.Go2Env, "__init__", no_env)
    huge = "1000000000"
    for argv in (["play", str(checkpoint), "--num-envs", huge, "--out", str(tmp_path / "p.usda")],
                 ["velocity", str(checkpoint), "--num-envs", huge, "--out-dir", str(tmp_path / "v")],
                 ["video", str(checkpoint), "--robots", huge, "--out", str(tmp_path / "w.mp4")]):
        assert eval_main(argv) == 2, argv
        assert f"{huge} envs (" in _one_line(capsys)
    assert compare_main(["--algos", "ppo", "--num-envs", huge, "--device", "cpu", "--terrain", "plane",
                         "--out", str(tmp_path / "cmp")]) == 2
    assert f"{huge} envs (--num-envs)" in _one_line(capsys)
    assert campaign_main([str(tmp_path / "camp"), "--plan", "smoke", "--num-envs", huge, "--budget-s", "60",
                          "--device", "cpu"]) == 2
    assert f"{huge} envs (--num-envs)" in _one_line(capsys) and not (tmp_path / "camp").exists()
    # the networks and the history count too: a 200000-step history is a 9 GB encoder layer (x4 with Adam)
    assert train_main(["--device", "cpu", "--num-envs", "2", "--terrain", "plane", "--log-dir", str(tmp_path / "r"),
                       "--set", "env.observations.history_length=200000"]) == 2
    err = _one_line(capsys)
    assert "2 envs (--num-envs) with env.observations.history_length 200000 need at least" in err
    assert "networks 34.3" in err and "rollout storage" in err  # o^H and the next o^H of 24 x 2 samples
    assert not any((tmp_path / d).exists() for d in ("v", "cmp", "r"))


def test_the_estimate_counts_the_networks_as_by_hand_and_the_storage_as_built(monkeypatch):
    import torch

    from slr_warp.algorithms.factory import build_storage
    from slr_warp.runners import memory
    from slr_warp.runners.config import env_shapes, train_config

    cfg = train_config("ppo", num_envs=10)
    cfg.env.observations.history_length = 4
    params, uses_history, extras = memory._parameter_count(cfg)
    # ppo: actor 45-512-256-128-12 and critic 45-512-256-128-1 (weights + biases) + 12 log-stds
    layers = lambda sizes: sum(a * b + b for a, b in zip(sizes, sizes[1:]))  # noqa: E731
    assert params == layers([45, 512, 256, 128, 12]) + layers([45, 512, 256, 128, 1]) + 12
    assert not uses_history and extras == 0
    parts = memory.memory_estimate(cfg)
    assert parts["networks"] == 4 * params * 4  # weights, gradients, Adam's two moments
    storage = build_storage(cfg.algorithm, 10, env_shapes(cfg.env))  # no history stored for ppo
    assert parts["rollout storage"] == sum(t.numel() * t.element_size() for t in vars(storage).values()
                                           if isinstance(t, torch.Tensor))
    assert parts["simulation"] == 10 * (32 * 1024 + 4 * 4 * 45)
    slr = train_config("slr", num_envs=10)
    kept = 2 * 10 * 45  # o^H and the next step's o^H
    assert memory.memory_estimate(slr)["rollout storage"] == 4 * 24 * 10 * (45 + kept + 3 * 12 + 7) + 4 * 60 * kept
    monkeypatch.setattr(memory, "available_bytes", lambda device: (10 ** 6, "a small machine's"))
    assert "more than a small machine's 0.0 GiB" in memory.memory_problem(cfg, "cpu")

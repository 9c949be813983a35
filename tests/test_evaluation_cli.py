"""Every ``slr_warp.cli.evaluate`` subcommand on tiny checkpoints from a short CPU training run:
outputs exist and hold what they should; bad input exits with status 2."""

import json

import numpy as np
import pytest
import torch

from slr_warp.cli.evaluate import main
from slr_warp.envs.factory import make_env
from slr_warp.evaluation.loading import load_policy
from slr_warp.runners import checkpoint as ckpt
from slr_warp.runners.config import train_config
from slr_warp.runners.on_policy_runner import OnPolicyRunner

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _train(algo: str, log_dir):
    cfg = train_config(algo, num_envs=2, seed=5, terrain="plane")
    cfg.algorithm.ppo.num_steps_per_env = 8
    cfg.runner.save_interval = 1
    torch.manual_seed(cfg.seed)
    OnPolicyRunner(make_env(cfg, "cpu"), cfg, log_dir).learn(1)
    return log_dir / "model_1.pt"


@pytest.fixture(scope="session")
def checkpoints(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    return {algo: _train(algo, root / algo) for algo in ("slr", "ppo")}


@pytest.fixture(scope="session")
def exported(checkpoints, tmp_path_factory):
    out = tmp_path_factory.mktemp("exported")
    assert main(["export", str(checkpoints["slr"]), "--out-dir", str(out)]) == 0
    return out


def _png_size(path):
    from PIL import Image

    assert path.stat().st_size > 1000
    with Image.open(path) as image:
        return image.size


def test_load_policy_rebuilds_the_trained_weights(checkpoints):
    for algo, path in checkpoints.items():
        policy, cfg = load_policy(path, "cpu")
        saved = ckpt.read(path)["algorithm"]["model"]
        assert cfg.algo == algo and cfg.terrain == "plane"
        assert set(policy.state_dict()) == set(saved)
        for name, value in policy.state_dict().items():
            assert torch.equal(value, saved[name]), name
        assert hasattr(policy, "encode") == (algo == "slr")


def test_velocity(checkpoints, tmp_path, capsys):
    args = ["velocity", str(checkpoints["slr"]), str(checkpoints["slr"]), "--num-envs", "2", "--seeds", "1", "2",
            "--commands-per-env", "2", "--hold", "0.4", "--settle", "0.2", "--out-dir", str(tmp_path)]
    assert main(args) == 0
    report = json.loads((tmp_path / "velocity.json").read_text())
    assert report["method"] == "slr" and report["protocol"]["ranges"] == [1.0, 2.0]
    assert set(report["results"]) == {"[-1, 1]", "[-2, 2]"}
    for result in report["results"].values():
        assert result["seed_count"] == 4 and len(result["runs"]) == 4  # 2 checkpoints x 2 seeds
        for key in ("lvte_norm_mean", "lvte_norm_std", "lvte_per_component_mean", "avte_mean", "avte_std",
                    "lvte_norm_env_mean", "avte_env_std"):
            assert result[key] is not None and 0.0 <= result[key] < 50.0, key
        assert 0.0 <= result["fall_rate"] <= 1.0
        # 2 envs x 2 windows x 10 measured steps per run at most
        assert all(0 < run["valid_samples"] <= 40 for run in result["runs"])
    # a harder range gives larger errors for a policy that barely moves
    assert report["results"]["[-2, 2]"]["lvte_norm_mean"] > report["results"]["[-1, 1]"]["lvte_norm_mean"]
    table = (tmp_path / "velocity.md").read_text()
    assert "| slr | [-1, 1] |" in table and "| LVTE norm | LVTE per component | AVTE |" in table
    assert "| slr | [-2, 2] |" in capsys.readouterr().out


def test_terrain(checkpoints, tmp_path):
    args = ["terrain", str(checkpoints["slr"]), "--track", "step:height=0.1", "--track",
            "stairs_up:height=0.16,tread=0.29", "--trials", "2", "--time-limit", "0.5", "--out-dir", str(tmp_path)]
    assert main(args) == 0
    report = json.loads((tmp_path / "terrain.json").read_text())
    assert [t["track"] for t in report["tracks"]] == ["step_10cm", "stairs_up_16x29cm"]
    for track in report["tracks"]:
        assert track["trial_count"] == 2
        for key in ("success_rate", "fall_rate", "off_track_rate", "timeout_rate", "progress_mean"):
            assert 0.0 <= track[key] <= 1.0, key
        assert track["success_rate"] == 0.0  # 0.5 s is too short to reach any goal line
        assert 0 <= track["edges_climbed_min"] <= track["edges_climbed_max"] <= track["edge_count"]
    assert report["tracks"][1]["edge_count"] == 10
    assert {"max_step_height_m", "max_step_height_any_m", "mean_success_rate"} <= set(report["summary"])
    assert "stairs_up_16x29cm" in (tmp_path / "terrain.md").read_text()


def test_latent(checkpoints, tmp_path):
    args = ["latent", str(checkpoints["slr"]), "--num-envs", "2", "--time-limit", "0.6", "--out-dir", str(tmp_path)]
    assert main(args) == 0
    assert _png_size(tmp_path / "latent_tsne.png") == (1400, 600)
    summary = json.loads((tmp_path / "latent_tsne.json").read_text())
    assert summary["latent_dim"] == 20 and 4 <= summary["embedded_points"] <= 2 * 30
    assert list(summary["points_per_segment"]) == ["start", "slope_up", "stairs_down", "flat", "stairs_up", "end"]
    data = np.load(tmp_path / "latent_tsne.npz")
    assert data["z"].shape == (summary["embedded_points"], 20) and data["embedding"].shape[1] == 2


def test_latent_refuses_a_method_without_latent(checkpoints, tmp_path, capsys):
    assert main(["latent", str(checkpoints["ppo"]), "--out-dir", str(tmp_path)]) == 2
    assert "no latent" in capsys.readouterr().err


def test_curves(checkpoints, tmp_path):
    from torch.utils.tensorboard import SummaryWriter

    runs = []
    for label, offset in (("slr", 1.0), ("ppo", 0.0)):
        for seed in range(3):
            run = tmp_path / f"{label}_{seed}"
            with SummaryWriter(log_dir=str(run)) as writer:
                for it in range(1, 11):
                    writer.add_scalar("episode/reward", offset + 0.1 * it + 0.01 * seed, it)
                    writer.add_scalar("terrain/mean_level", 0.2 * it, it)
            runs.append(f"{label}={run}")
    runs.append(f"tiny={checkpoints['ppo'].parent}")  # a real run: 1 iteration, no terrain level
    out = tmp_path / "curves.png"
    assert main(["curves", *runs, "--out", str(out)]) == 0
    assert _png_size(out) == (1400, 500)
    summary = json.loads(out.with_suffix(".json").read_text())
    slr = summary["slr"]["episode/reward"]
    assert slr["run_count"] == 3 and slr["last_iteration"] == 10
    assert slr["final_mean"] == pytest.approx(1.0 + 1.0 + 0.01, abs=1e-5)
    assert slr["final_std"] == pytest.approx(np.std([0.0, 0.01, 0.02]), abs=1e-5)
    assert summary["tiny"]["terrain/mean_level"] is None
    assert main(["curves", str(tmp_path / "nowhere"), "--out", str(out)]) == 2


def test_export_writes_the_files(exported):
    for name in ("policy.pt", "policy.onnx", "policy.json"):
        assert (exported / name).stat().st_size > 0
    assert json.loads((exported / "policy.json").read_text())["method"] == "slr"


@pytest.mark.parametrize("source", ["checkpoint", "torchscript"])
def test_play_writes_a_usd_with_time_samples(checkpoints, exported, tmp_path, source):
    from pxr import Usd

    policy = checkpoints["slr"] if source == "checkpoint" else exported / "policy.pt"
    out = tmp_path / "play.usda"
    args = ["play", str(policy), "--num-envs", "2", "--command", "0.5,0,0:0.2", "--command", "0,0,1:0.2",
            "--out", str(out)]
    assert main(args) == 0
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 50 and stage.GetEndTimeCode() == 20
    sampled = [a for prim in stage.Traverse() for a in prim.GetAttributes()
               if a.GetName() == "xformOp:translate" and a.GetNumTimeSamples() >= 21]
    assert len(sampled) >= 2 * 13  # every body of both robots moves


def test_sim2sim(exported, checkpoints, tmp_path, capsys):
    assert main(["sim2sim", str(exported / "policy.onnx"), "--duration", "0.5", "--out-dir", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "sim2sim.json").read_text())
    assert result["duration_s"] == pytest.approx(0.5) and 0.0 < result["elapsed_s"] <= 0.5 + 1e-9
    assert result["commanded_distance_m"] == pytest.approx(0.25)  # 0.5 m/s held for 0.5 s
    # the verdicts follow from the measured numbers
    assert result["fell"] == (result["fall_time_s"] is not None)
    assert abs(result["distance_along_command_m"]) <= result["distance_m"] + 1e-9
    assert result["walks"] == (not result["fell"] and result["distance_along_command_m"] >= 0.5 * 0.25)
    assert result["mean_speed_along_command"] == pytest.approx(result["distance_along_command_m"] / result["elapsed_s"])
    assert 0.05 < result["mean_base_height_m"] < 0.6  # a Go2 base, standing or crouching, above the floor
    assert "MuJoCo:" in capsys.readouterr().out
    # a checkpoint is exported first
    assert main(["sim2sim", str(checkpoints["ppo"]), "--duration", "0.1", "--out-dir", str(tmp_path / "p")]) == 0
    assert (tmp_path / "p" / "policy.onnx").is_file()


@pytest.mark.parametrize("args", [
    ["velocity", "missing.pt"],
    ["terrain", "missing.pt"],
    ["play", "missing.pt"],
    ["sim2sim", "missing.onnx"],
    ["export", "missing.pt"],
    ["velocity", "x.pt", "--no-such-flag"],
    ["nonsense"],
    [],
])
def test_bad_input_exits_with_2(args, capsys):
    assert main(args) == 2
    assert capsys.readouterr().err


def test_foreign_files_and_bad_options_exit_with_2(checkpoints, tmp_path, capsys):
    text = tmp_path / "notes.pt"
    text.write_text("not a checkpoint")
    assert main(["velocity", str(text)]) == 2
    assert "is not a torch checkpoint or TorchScript file" in capsys.readouterr().err
    assert main(["terrain", str(checkpoints["slr"]), "--track", "stairs:height=1"]) == 2
    assert "unknown track kind" in capsys.readouterr().err
    assert main(["play", str(checkpoints["slr"]), "--command", "fast"]) == 2
    assert main(["sim2sim", str(checkpoints["slr"]), "--command", "1,2"]) == 2
    assert main(["velocity", str(checkpoints["slr"]), "--settle", "9"]) == 2
    assert main(["velocity", str(checkpoints["slr"]), "--device", "cuda:7"]) == 2


def test_input_is_checked_before_anything_runs_and_leaves_no_folder(checkpoints, tmp_path, capsys):
    good = str(checkpoints["slr"])
    out = tmp_path / "never"
    d, usd = ["--out-dir", str(out)], ["--out", str(out / "play.usda")]
    cases = [
        (["velocity", good, str(tmp_path / "missing.pt"), *d], "checkpoint #2 '"),  # before the first one runs
        (["velocity", str(checkpoints["slr"].parent), *d], "is a folder: pass one of its model_N.pt checkpoints, e.g."),
        (["velocity", good, "--hold", "0.5", "--settle", "1", *d], "--settle (1.0) must be shorter than --hold (0.5)"),
        (["terrain", good, "--track", "moon", *d], "unknown track kind 'moon'"),
        (["play", good, "--command", "nan,0,0:4", *usd], "needs finite values, got vx = nan"),
        (["play", good, "--command", "0,0,0:inf", *usd], "needs finite values, got duration_s = inf"),
        (["play", good, "--out", str(out / "play.txt")], "give a path ending in .usda, .usdc or .usd"),
        (["play", good, "--terrain", "moon", *usd], "unknown terrain 'moon'"),
        (["sim2sim", good, "--command", "nan,0,0", *d], "expected three finite numbers VX,VY,YAW"),
        (["sim2sim", good, "--metadata", str(tmp_path / "none.json"), *d], "--metadata '"),
        (["curves", str(tmp_path / "no_run"), "--out", str(out / "c.png")], "run folder #1 '"),
        (["curves", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out / "c.png")],
         f"run folder #1 '{tmp_path / 'a'}' does not exist"),  # every run is checked, not only the last
        (["curves", f"mine={tmp_path / 'c'}", "--out", str(out / "c.png")], "run folder #1 (mine) '"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err, (argv, err)
        assert not out.exists(), argv  # a refused command leaves no output folder
    # good input still gets its output folder, made when the results are written
    assert main(["export", good, "--out-dir", str(out / "deep" / "exported")]) == 0
    assert (out / "deep" / "exported" / "policy.onnx").is_file()


def test_bad_onnx_and_metadata_are_named(exported, tmp_path):
    pytest.importorskip("onnxruntime")
    from slr_warp.evaluation.sim2sim import Sim2SimProtocol, run_sim2sim

    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(ValueError, match="'.*junk.onnx' is not a loadable ONNX policy"):
        run_sim2sim(junk, Sim2SimProtocol(duration_s=0.1), exported / "policy.json")
    meta = json.loads((exported / "policy.json").read_text())
    del meta["kp"]
    (tmp_path / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"meta.json' has no entry 'kp': pass the .json that export writes"):
        run_sim2sim(exported / "policy.onnx", Sim2SimProtocol(duration_s=0.1), tmp_path / "meta.json")

"""Bad values on the command line end in an error that names the flag, before any work starts."""

import math
import zipfile

import pytest

from slr_warp.tools import bench, capture_probe
from slr_warp.checks import input_problems, number_problems, output_problems, unwritable
from slr_warp.cli.compare import main as compare_main
from slr_warp.cli.evaluate import main as eval_main
from slr_warp.terrains.cli import main as terrain_main


def test_number_rules():
    assert number_problems({"--a": (1, ">=1"), "--b": (0.0, ">=0"), "--c": (None, ">0"), "--d": ([1.0, 2.0], ">0")}) == []
    assert number_problems({"--a": (0, ">=1")}) == ["--a must be >= 1, got 0"]
    assert number_problems({"--b": (-0.1, ">=0")}) == ["--b must be >= 0, got -0.1"]
    assert number_problems({"--c": (math.nan, ">0")}) == ["--c must be finite, got nan"]
    assert number_problems({"--d": ([1.0, -2.0], ">0")}) == ["--d must be > 0, got -2.0"]
    assert number_problems({"--e": (math.inf, ">0")}) == ["--e must be finite, got inf"]


def test_unwritable_folders(tmp_path):
    assert unwritable(tmp_path / "new" / "deep") is None and (tmp_path / "new" / "deep").is_dir()
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert unwritable(blocker / "sub") == unwritable(blocker) == f"'{blocker}' is a file, not a folder"
    assert not list((tmp_path / "new" / "deep").iterdir())  # the probe file is gone
    problems = output_problems({"--ok": tmp_path / "new", "--none": None, "--bad": blocker / "sub"})
    assert problems == [f"--bad: cannot write to '{blocker / 'sub'}': {unwritable(blocker / 'sub')}"]


@pytest.mark.parametrize("argv, message", [
    (["sim2sim", "p.onnx", "--duration", "0"], "--duration must be > 0, got 0.0"),
    (["sim2sim", "p.onnx", "--duration", "-1"], "--duration must be > 0, got -1.0"),
    (["terrain", "m.pt", "--horizontal-scale", "nan"], "--horizontal-scale must be finite, got nan"),
    (["curves", "run", "--smooth", "0"], "--smooth must be >= 1, got 0"),
    (["velocity", "m.pt", "--ranges", "1", "-2"], "--ranges must be > 0, got -2.0"),
])
def test_eval_rejects_out_of_range_numbers(argv, message, capsys):
    assert eval_main(argv) == 2
    assert message in capsys.readouterr().err


def test_eval_rejects_an_output_folder_it_cannot_write(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    checkpoint = tmp_path / "m.pt"
    zipfile.ZipFile(checkpoint, "w").close()  # what the checks read of a checkpoint without torch: a zip archive
    assert eval_main(["export", str(checkpoint), "--out-dir", str(blocker / "x")]) == 2
    assert f"--out-dir: cannot write to '{blocker / 'x'}'" in capsys.readouterr().err
    assert eval_main(["curves", str(tmp_path), "--out", str(blocker / "x" / "c.png")]) == 2
    assert "--out: cannot write to" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--device", "cpu", "--num-envs", "0"], "--num-envs must be >= 1, got 0"),
    (["--device", "cpu", "--steps", "0"], "--steps must be >= 1, got 0"),
    (["--device", "cpu", "--terrain", "moon"], "unknown terrain 'moon'"),
    (["--device", "gpu"], "unknown device 'gpu'"),
    (["--device", "cpu", "--algo", "dreamer"], "invalid choice: 'dreamer'"),
])
def test_bench_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        bench.main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_capture_probe_usage_errors(capsys):
    for argv, message in ((["--num-envs", "0"], "--num-envs must be >= 1"), (["--device", "gpu"], "unknown device")):
        with pytest.raises(SystemExit) as exit_info:
            capture_probe.main(argv)
        assert exit_info.value.code == 2
        assert message in capsys.readouterr().err


@pytest.mark.parametrize("module, argv, message", [
    ("slr_warp.tools.bench", ["--help"], "--solver-sweep"),
    ("slr_warp.tools.bench", ["--device", "cpu", "--steps", "0"], "--steps must be >= 1, got 0"),
    ("slr_warp.tools.bench", ["--device", "cpu", "--solver-sweep", "10"], "got '10'"),
    ("slr_warp.tools.capture_probe", ["--num-envs", "0"], "--num-envs must be >= 1"),
])
def test_bench_and_probe_answer_usage_before_loading_torch_and_warp(module, argv, message):
    import subprocess
    import sys

    script = (f"import sys, {module} as m\n"
              f"try:\n    m.main({argv!r})\n"
              "except SystemExit as exc:\n    print(exc)\n"
              "print('torch' in sys.modules, 'warp' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.stdout.split()[-2:] == ["False", "False"], done.stdout + done.stderr
    assert message in done.stdout + done.stderr


def test_compare_checks_its_evaluation_values(tmp_path, capsys):
    assert compare_main(["--eval-envs", "0", "--out", str(tmp_path)]) == 2
    assert "--eval-envs must be >= 1, got 0" in capsys.readouterr().err
    assert compare_main(["--settle-s", "0.5", "--hold-s", "0.2", "--out", str(tmp_path)]) == 2
    assert "--settle-s (0.5) must be shorter than --hold-s (0.2)" in capsys.readouterr().err


def test_compare_refuses_repeats_fractions_held_runs_and_bad_terrains_before_training(tmp_path, capsys):
    out = tmp_path / "cmp"
    base = ["--num-envs", "2", "--iterations", "1", "--device", "cpu", "--out", str(out)]
    for argv, message in ((["--seeds", "1", "1"], "--seeds names 1 more than once"),
                          (["--algos", "ppo", "ppo"], "--algos names ppo more than once"),
                          (["--final-window", "5"], "--final-window is a fraction of the iterations, in (0, 1], got 5.0"),
                          (["--terrain", "moon"], "unknown terrain 'moon'")):
        assert compare_main(base + argv) == 2, argv
        assert message in capsys.readouterr().err
        assert not out.exists(), argv
    (out / "ppo_s1").mkdir(parents=True)
    (out / "ppo_s1" / "model_1.pt").write_bytes(b"")
    assert compare_main(base) == 2
    assert "already holds runs (ppo_s1/model_1.pt, ...)" in capsys.readouterr().err


def test_output_checks_can_leave_no_folder_behind(tmp_path):
    deep = tmp_path / "a" / "b" / "c"
    assert unwritable(deep, keep=False) is None and not (tmp_path / "a").exists()
    assert output_problems({"--out": deep}, keep=False) == [] and not (tmp_path / "a").exists()
    assert unwritable(deep) is None and deep.is_dir()  # kept by default


def test_input_paths_are_named_with_what_they_should_be(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "model_3.pt").write_bytes(b"")
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    archive = tmp_path / "ok.pt"
    zipfile.ZipFile(archive, "w").close()
    assert input_problems({"checkpoint": tmp_path / "none.pt", "skipped": None}) == [
        f"checkpoint '{tmp_path / 'none.pt'}' does not exist"]
    assert input_problems({"checkpoint": run}) == [
        f"checkpoint '{run}' is a folder: pass one of its model_N.pt checkpoints, e.g. {run / 'model_3.pt'}"]
    assert input_problems({"policy": tmp_path}, want="torch file") == [f"policy '{tmp_path}' is a folder: pass a file"]
    assert input_problems({"c": text}, want="torch file") == [
        f"c '{text}' is not a torch checkpoint or TorchScript file (those are zip archives)"]
    assert input_problems({"c": archive}, want="torch file") == [] and input_problems({"c": text}) == []
    assert input_problems({"run folder": text}, want="folder") == [f"run folder '{text}' is not a folder"]


def test_terrain_cli_refuses_a_folder_and_a_grid_too_fine_to_hold(tmp_path, capsys):
    folder = tmp_path / "scene.usda"
    folder.mkdir()
    for argv, message in (([str(folder)], "output '" + str(folder) + "' is a folder"),
                          ([str(tmp_path / "new" / "t.usda"), "--horizontal-scale", "0.0005"],
                           "more than 50,000,000: use a larger horizontal_scale"),
                          ([str(tmp_path / "new" / "t.usda"), "--preview", "/proc/none/p.png"], "--preview: cannot write")):
        with pytest.raises(SystemExit) as exit_info:
            terrain_main(argv)
        assert exit_info.value.code == 2
        assert message in capsys.readouterr().err, argv
        assert not (tmp_path / "new").exists()


def test_bench_and_probe_refuse_a_folder_for_their_json(tmp_path, capsys):
    for module in (bench, capture_probe):
        with pytest.raises(SystemExit) as exit_info:
            module.main(["--device", "cuda", "--json", str(tmp_path)])
        assert exit_info.value.code == 2
        assert f"--json '{tmp_path}' is a folder: give a file name inside it" in capsys.readouterr().err


def test_terrain_cli_seed_range_and_no_abbreviations(tmp_path, capsys):
    out = str(tmp_path / "t.usda")
    for argv, message in (([out, "--seed", "-1"], "--seed must be in [0, 2**32), got -1"),
                          ([out, "--lev", "2"], "unrecognized arguments: --lev 2"),
                          ([out, "--levels", "0"], "must be >= 1, got 0, 20 (set by --levels, --columns)"),
                          ([out, "--cell-size", "nan"], "cell_size must be positive, got nan (set by --cell-size)")):
        with pytest.raises(SystemExit) as exit_info:
            terrain_main(argv)
        assert exit_info.value.code == 2
        assert message in capsys.readouterr().err


def test_device_index_must_be_a_number():
    from slr_warp.envs.device import DeviceError, resolve_device

    for name in ("cuda:x", "cuda:-1", "cuda:"):
        with pytest.raises(DeviceError, match="cuda:N with N a GPU index"):
            resolve_device(name)


@pytest.mark.filterwarnings("ignore:`torch.jit.script` is deprecated:DeprecationWarning")
@pytest.mark.filterwarnings("ignore:`torch.jit.save` is deprecated:DeprecationWarning")
def test_an_exported_torchscript_policy_is_not_taken_for_a_checkpoint(tmp_path):
    import torch

    from slr_warp.runners import checkpoint as ckpt

    path = tmp_path / "policy.pt"
    torch.jit.save(torch.jit.script(torch.nn.Linear(2, 2)), str(path))
    with pytest.raises(ckpt.CheckpointError, match="exported TorchScript policy, not a training checkpoint"):
        ckpt.read(path)


def test_curves_want_a_png_and_logged_tags(tmp_path, capsys):
    from torch.utils.tensorboard import SummaryWriter

    run = tmp_path / "run"
    with SummaryWriter(str(run)) as writer:
        for step in range(3):
            writer.add_scalar("episode/reward", float(step), step)
    assert eval_main(["curves", str(run), "--out", str(tmp_path / "c.txt")]) == 2
    assert "the plot is a PNG" in capsys.readouterr().err
    assert eval_main(["curves", str(run), "--tags", "bogus/tag", "--out", str(tmp_path / "c.png")]) == 2
    assert "--tags: no run logged bogus/tag" in capsys.readouterr().err
    assert eval_main(["curves", str(run), "--tags", "episode/reward", "--out", str(tmp_path / "c.png")]) == 0
    assert eval_main(["curves", str(run), "--out", str(tmp_path / "d.png")]) == 0  # default tags: no terrain level here
    assert (tmp_path / "c.png").stat().st_size > 1000


def test_track_option_values_are_named_when_they_are_not_numbers():
    from slr_warp.evaluation.terrain_suite import parse_track

    with pytest.raises(ValueError, match=r"--track 'step:height=abc': height='abc' must be a number"):
        parse_track("step:height=abc")
    with pytest.raises(ValueError, match=r"step_count='2.5' must be an integer"):
        parse_track("stairs_up:step_count=2.5")
    assert parse_track("step:height=0.2").height == pytest.approx(0.2)


def test_sim2sim_names_metadata_that_is_not_json(tmp_path):
    pytest.importorskip("mujoco")
    pytest.importorskip("onnxruntime")
    from slr_warp.evaluation.sim2sim import Sim2SimProtocol, run_sim2sim

    meta = tmp_path / "notes.json"
    meta.write_text("not json")
    with pytest.raises(ValueError, match=r"policy metadata '.*notes.json' is not the JSON that export writes"):
        run_sim2sim(tmp_path / "policy.onnx", Sim2SimProtocol(duration_s=0.1), meta)


def test_eval_reports_a_subcommand_flag_with_that_subcommand_usage(capsys):
    assert eval_main(["velocity", "x.pt", "--bogus"]) == 2
    err = capsys.readouterr().err
    assert "usage: slr-eval velocity" in err and "slr-eval velocity: error: unrecognized arguments: --bogus" in err


def test_warp_starts_without_the_no_driver_warning_but_keeps_other_output():
    import subprocess
    import sys

    code = ("import sys; from slr_warp.envs.device import hide_warp_messages; hide_warp_messages(); "
            "import warp as wp; print('devices', wp.get_devices()); print('own line', file=sys.stderr)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "devices" in done.stdout and "own line" in done.stderr
    assert "Could not find or load the NVIDIA CUDA driver" not in done.stderr


def test_a_slow_start_is_explained_and_a_quick_one_is_silent(capsys):
    import time

    from slr_warp.envs.device import compile_notice

    with compile_notice(after_s=0.05):
        time.sleep(0.3)
    err = capsys.readouterr().err
    assert "compiles its Warp kernels" in err and "started in" in err
    with compile_notice(after_s=5.0):
        pass
    assert capsys.readouterr().err == ""


def test_evaluation_loops_draw_progress_only_when_a_command_asks():
    import io

    from rich.console import Console

    from slr_warp.evaluation import progress as progress_module

    with progress_module.progress("quiet loop", 3) as advance:
        advance(1)  # library use: nothing drawn, nothing fails
    out = io.StringIO()
    progress_module.show_progress(Console(file=out, force_terminal=True, width=100))
    try:
        with progress_module.progress("velocity tracking", 4) as advance:
            for _ in range(4):
                advance(1)
    finally:
        progress_module._console = None
    assert "velocity tracking" in out.getvalue()


def test_a_video_larger_than_4k_is_refused_first(tmp_path, capsys):
    policy = tmp_path / "model_1.pt"
    zipfile.ZipFile(policy, "w").close()
    assert eval_main(["video", str(policy), "--width", "4000", "--out", str(tmp_path / "w.mp4")]) == 2
    err = capsys.readouterr().err
    assert "--width 4000 is larger than the 3840 px a robot's picture can have" in err and len(err.splitlines()) == 1


def test_curves_name_a_damaged_event_file_and_read_one_cut_short(tmp_path, capsys):
    from torch.utils.tensorboard import SummaryWriter

    runs = []
    for name in ("damaged", "cut"):
        with SummaryWriter(str(tmp_path / name)) as writer:
            for step in range(20):
                writer.add_scalar("episode/reward", float(step), step)
        runs.append(next((tmp_path / name).glob("events.out.tfevents.*")))
    data = bytearray(runs[0].read_bytes())
    for i in range(len(data) // 2, len(data) // 2 + 40):
        data[i] ^= 0x5A
    runs[0].write_bytes(bytes(data))
    runs[1].write_bytes(runs[1].read_bytes()[:-7])  # the last record cut short, as a run killed mid-write leaves it
    assert eval_main(["curves", str(tmp_path / "damaged"), "--out", str(tmp_path / "d.png")]) == 2
    err = capsys.readouterr().err
    assert f"run folder #1: the event file {runs[0].name} is damaged at record" in err and "--tags" not in err
    assert eval_main(["curves", str(tmp_path / "cut"), "--out", str(tmp_path / "c.png")]) == 0

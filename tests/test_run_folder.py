"""A run folder holds one run: locked while written, never mixed, overwritten or given non-finite weights."""

import os
import re
import shutil
import signal
import subprocess
import sys

import pytest
import torch

from slr_warp.cli.train import main as train_main
from slr_warp.runners import checkpoint as ckpt
from slr_warp.runners.run_folder import LOCK_NAME, FolderInUse, RunLock
from test_runner import make_runner, small_config

# the flags of small_config("ppo"): a resume with them is the same configuration
FLAGS = ["--device", "cpu", "--num-envs", "4", "--seed", "7", "--algo", "ppo", "--save-interval", "1",
         "--set", "algorithm.ppo.num_steps_per_env=8"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 2-iteration run folder: config.json, model_1.pt, model_2.pt."""
    folder = tmp_path_factory.mktemp("runA") / "run"
    make_runner(small_config("ppo"), folder).learn(2)
    return folder


@pytest.fixture
def no_env(monkeypatch):
    import slr_warp.envs.factory as factory

    def refuse(*args, **kwargs):
        raise AssertionError("the env was built before the input was refused")

    monkeypatch.setattr(factory, "make_env", refuse)


def _files(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def test_resume_judges_later_checkpoints_by_the_stored_iteration(run, tmp_path, capsys, no_env):
    folder = tmp_path / "run"
    shutil.copytree(run, folder)
    shutil.copy(folder / "model_1.pt", folder / "best.pt")  # iteration 1 under another name
    before = _files(folder)
    assert train_main([*FLAGS, "--resume", str(folder / "best.pt"), "--max-iterations", "3"]) == 2
    err = capsys.readouterr().err
    assert "holds later checkpoints (model_2.pt) than best.pt (iteration 1)" in err and len(err.splitlines()) == 1
    assert _files(folder) == before and not (folder / LOCK_NAME).exists()


def test_resume_into_a_folder_of_another_run_is_refused(run, tmp_path, capsys, no_env):
    other = tmp_path / "runB"
    make_runner(small_config("ppo"), other).learn(1)
    before = _files(other)
    assert train_main([*FLAGS, "--resume", str(run / "model_2.pt"), "--log-dir", str(other), "--max-iterations", "3"]) == 2
    err = capsys.readouterr().err
    assert f"--log-dir {other} holds another run (config.json, model_1.pt)" in err and "mix" in err
    assert _files(other) == before
    # a copied checkpoint of another configuration in a folder whose config.json is this run's
    foreign = tmp_path / "runC"
    shutil.copytree(run, foreign)
    cfg = small_config("ppo")
    cfg.env.rewards.tracking_sigma = 0.5
    make_runner(cfg, tmp_path / "runD").learn(1)
    shutil.copy(tmp_path / "runD" / "model_1.pt", foreign / "theirs.pt")
    assert train_main([*FLAGS, "--set", "env.rewards.tracking_sigma=0.5", "--resume", str(foreign / "theirs.pt"),
                       "--max-iterations", "3"]) == 2
    assert "belongs to another run than theirs.pt (env.rewards.tracking_sigma" in capsys.readouterr().err



def test_a_checkpoint_without_an_iteration_is_refused_with_what_to_resume_instead(run, tmp_path, capsys, no_env):
    state = ckpt.read(run / "model_1.pt")
    state["iteration"] = "one"  # written by another program that reused the layout
    ckpt.write_atomic(tmp_path / "other.pt", state)
    assert train_main([*FLAGS, "--resume", str(tmp_path / "other.pt"), "--max-iterations", "3"]) == 2
    err = capsys.readouterr().err
    assert "stores no iteration" in err and "resume from a model_N.pt of a run folder" in err
    assert len(err.strip().splitlines()) == 1

def test_a_new_run_is_refused_a_folder_holding_a_run_even_without_checkpoints(tmp_path, capsys, no_env):
    folder = tmp_path / "stopped_early"
    folder.mkdir()
    (folder / "config.json").write_text("{}")  # what a run stopped inside its first iteration leaves
    assert train_main([*FLAGS, "--log-dir", str(folder), "--max-iterations", "1"]) == 2
    assert "already holds a run (config.json)" in capsys.readouterr().err
    assert (folder / "config.json").read_text() == "{}"


def _hold_lock(folder):
    """A process that takes the lock of ``folder`` and says so on stdout, then waits for stdin."""
    code = ("import sys; from slr_warp.runners.run_folder import RunLock; "
            f"lock = RunLock({str(folder)!r}).acquire(); print('locked', flush=True); sys.stdin.read()")
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "locked"  # waits for the event, not for a time
    return proc


def test_a_folder_written_by_a_live_process_is_refused_and_a_dead_ones_lock_taken_over(tmp_path, capsys, no_env):
    folder = tmp_path / "busy"
    holder = _hold_lock(folder)
    try:
        assert train_main([*FLAGS, "--log-dir", str(folder), "--max-iterations", "1"]) == 2
        err = capsys.readouterr().err
        assert f"--log-dir {folder} is in use by process {holder.pid} on" in err and len(err.splitlines()) == 1
        assert sorted(p.name for p in folder.iterdir()) == [LOCK_NAME]  # nothing of this run was written
        with pytest.raises(FolderInUse):
            RunLock(folder).acquire()
    finally:
        holder.kill()  # as kill -9: its lock file stays behind, its lock does not
        holder.wait()
    assert f"process {holder.pid} " in (folder / LOCK_NAME).read_text()
    with RunLock(folder) as lock:
        assert f"process {os.getpid()} " in lock.path.read_text()
    assert not (folder / LOCK_NAME).exists()


def test_two_training_runs_into_one_folder_the_second_is_refused(tmp_path, capsys):
    # the first run holds the lock from before its environment is built to its end
    folder = tmp_path / "shared"
    first = subprocess.Popen([sys.executable, "-m", "slr_warp.cli.train", *FLAGS, "--terrain", "plane",
                              "--max-iterations", "100000", "--log-dir", str(folder)],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in first.stdout:  # its start line comes once the folder is claimed
            if line.startswith("training ppo"):
                break
        else:
            pytest.fail("the first run ended before it started training")
        assert train_main([*FLAGS, "--terrain", "plane", "--log-dir", str(folder), "--max-iterations", "1"]) == 2
        assert f"is in use by process {first.pid}" in capsys.readouterr().err
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=300)
    assert first.returncode == 130  # it stopped cleanly, at an iteration boundary, unharmed by the second


@pytest.fixture(scope="module")
def nan_checkpoint(run, tmp_path_factory):
    state = torch.load(run / "model_1.pt", weights_only=True)
    name = next(iter(state["algorithm"]["model"]))
    state["algorithm"]["model"][name].view(-1)[0] = float("nan")
    path = tmp_path_factory.mktemp("nan") / "model_1.pt"
    torch.save(state, path)  # valid checksums: the damage is in the numbers
    return path, name


def test_non_finite_weights_are_refused_at_load_everywhere_before_any_work(nan_checkpoint, tmp_path, capsys, no_env):
    from slr_warp.cli.evaluate import main as eval_main

    path, name = nan_checkpoint
    with pytest.raises(ckpt.CheckpointError, match=re.escape(f"holds non-finite (NaN or infinite) weights in model.{name}")):
        ckpt.read(path)
    assert train_main([*FLAGS, "--resume", str(path), "--max-iterations", "3", "--log-dir", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "holds non-finite (NaN or infinite) weights" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r").exists()
    for argv in (["velocity", str(path), "--out-dir", str(tmp_path / "v")],
                 ["export", str(path), "--out-dir", str(tmp_path / "e")],
                 ["play", str(path), "--out", str(tmp_path / "p" / "play.usda")],
                 ["sim2sim", str(path), "--out-dir", str(tmp_path / "s")]):
        assert eval_main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "holds non-finite (NaN or infinite) weights" in err and len(err.splitlines()) == 1, argv
    assert not any((tmp_path / d).exists() for d in "veps")


def test_a_damaged_checkpoint_is_named_by_its_path_not_a_temporary_one(run, tmp_path):
    from test_checkpoint_integrity import _flip_inside_a_tensor

    bad = _flip_inside_a_tensor(run / "model_1.pt", tmp_path / "model_1.pt")
    with pytest.raises(ckpt.CheckpointError) as info:
        ckpt.read(bad)
    message = str(info.value)
    assert message.startswith(f"'{bad}' is damaged: its record data/") and ".tmp" not in message
    assert "model_1.pt." not in message  # the archive's inner folder, named after the file it was saved to


def test_a_full_disk_is_one_line_and_leaves_no_partial_checkpoint(tmp_path, capsys, monkeypatch):
    real_save = torch.save

    def save_to_a_full_disk(obj, path, *args, **kwargs):
        with open("/dev/full", "wb") as full:  # every write: ENOSPC
            real_save(obj, full)

    folder = tmp_path / "run"
    monkeypatch.setattr(torch, "save", save_to_a_full_disk)
    code = train_main([*FLAGS, "--terrain", "plane", "--log-dir", str(folder), "--max-iterations", "2"])
    err = capsys.readouterr().err
    assert code == 1 and f"cannot write {folder / 'model_1.pt'}: No space left on device" in err
    assert len(err.strip().splitlines()) == 1 and not list(folder.glob("*.pt*"))
    with pytest.raises(OSError, match="torch's writer failed .*is the disk full"):  # the writer's own wording
        ckpt.replace_atomically(tmp_path / "x.pt", lambda tmp: (_ for _ in ()).throw(
            RuntimeError("[enforce fail at inline_container.cc:626] . unexpected pos 64 vs 0")))
    assert not list(tmp_path.glob("x.pt*"))


def test_a_second_signal_while_the_checkpoint_is_written_names_that_iteration(tmp_path, monkeypatch):
    from slr_warp.signals import interrupt_on_stop_signals

    runner = make_runner(small_config("ppo"), tmp_path / "run")
    real_write = ckpt.write_atomic

    def interrupted(path, payload):
        if path.name == "model_2.pt":
            os.kill(os.getpid(), signal.SIGINT)  # deferred: the run is to stop at this boundary
            os.kill(os.getpid(), signal.SIGINT)  # the second: at once, inside the save
        real_write(path, payload)

    monkeypatch.setattr(ckpt, "write_atomic", interrupted)
    lines = []
    monkeypatch.setattr(runner.console, "print", lambda text, **kw: lines.append(text))
    with interrupt_on_stop_signals(defer=True) as stop:
        runner.learn(5, stop=stop)
    assert lines[-1] == ("stopped at once at the end of iteration 2, before its checkpoint was complete: not written "
                         "(the newest is model_1.pt)")
    assert sorted(p.name for p in (tmp_path / "run").iterdir() if p.suffix in (".pt", ".tmp")) == ["model_1.pt"]

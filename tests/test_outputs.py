"""A command writes each file whole and never over a file it did not write itself."""

import json
import signal
import subprocess
import sys
import time

import pytest

from slr_warp.cli.evaluate import main as eval_main
from slr_warp.outputs import LEDGER, Staged, overwrite_problems, record_written
from test_runner import one_iteration_checkpoint

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

VELOCITY = ["--num-envs", "2", "--seeds", "1", "--ranges", "1", "--commands-per-env", "1", "--hold", "0.2",
            "--settle", "0.1"]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return one_iteration_checkpoint(tmp_path_factory.mktemp("run"), "ppo")


def test_the_ledger_lets_a_command_replace_only_its_own_files(tmp_path):
    mine, theirs, user = tmp_path / "velocity.json", tmp_path / "terrain.json", tmp_path / "notes.txt"
    for path in (mine, theirs, user):
        path.write_text("old")
    record_written({mine: "slr-eval velocity", theirs: "slr-eval terrain"})
    assert overwrite_problems({mine: "slr-eval velocity", tmp_path / "new.json": "slr-eval velocity"}) == []
    problems = overwrite_problems({theirs: "slr-eval velocity", user: "slr-eval velocity", tmp_path: "x"})
    assert problems == [
        f"'{theirs}' exists and is slr-eval terrain's: slr-eval velocity replaces only files it wrote itself; "
        "give the output another name or folder",
        f"'{user}' exists and is not written by slr-eval velocity: slr-eval velocity replaces only files it wrote "
        "itself; give the output another name or folder",
        f"'{tmp_path}' is a folder: give the output another name"]


def test_staged_outputs_appear_together_or_not_at_all(tmp_path):
    out = tmp_path / "new" / "deep"
    files = {out / "a.json": "cmd", out / "b.md": "cmd"}
    with pytest.raises(KeyboardInterrupt):
        with Staged(files) as staged:
            staged.path(out / "a.json").write_text("half of the outputs")
            raise KeyboardInterrupt  # a stop before the second file
    assert not (tmp_path / "new").exists()  # nothing, not even the folders made for it
    with Staged(files) as staged:
        for path in files:
            staged.path(path).write_text(path.name)
        assert not (out / "a.json").exists()  # out of sight until the end
    assert sorted(p.name for p in out.iterdir()) == [LEDGER, "a.json", "b.md"]
    assert json.loads((out / LEDGER).read_text()) == {"a.json": "cmd", "b.md": "cmd"}


def test_eval_refuses_to_replace_a_checkpoint_or_a_campaign_state(checkpoint, tmp_path, capsys):
    run = checkpoint.parent
    before = checkpoint.read_bytes()
    assert eval_main(["export", str(checkpoint), "--out-dir", str(run), "--name", "model_1"]) == 2
    err = capsys.readouterr().err
    assert f"'{checkpoint}' exists and is not written by slr-eval export" in err
    assert checkpoint.read_bytes() == before and not (run / LEDGER).exists()
    campaign = tmp_path / "campaign"
    campaign.mkdir()
    (campaign / "campaign.json").write_text('{"plan": {}}')
    assert eval_main(["velocity", str(checkpoint), *VELOCITY, "--out-dir", str(campaign), "--name", "campaign"]) == 2
    assert f"'{campaign / 'campaign.json'}' exists and is not written by slr-eval velocity" in capsys.readouterr().err
    assert (campaign / "campaign.json").read_text() == '{"plan": {}}'


def test_a_rerun_replaces_what_the_command_wrote_and_nothing_else(checkpoint, tmp_path, capsys):
    out = tmp_path / "eval"
    assert eval_main(["velocity", str(checkpoint), *VELOCITY, "--out-dir", str(out)]) == 0
    first = (out / "velocity.json").read_text()
    assert json.loads((out / LEDGER).read_text()) == {"velocity.json": "slr-eval velocity",
                                                      "velocity.md": "slr-eval velocity"}
    assert eval_main(["velocity", str(checkpoint), *VELOCITY, "--out-dir", str(out), "--seeds", "2"]) == 0
    assert (out / "velocity.json").read_text() != first  # its own report: replaced
    assert eval_main(["export", str(checkpoint), "--out-dir", str(out), "--name", "velocity"]) == 2  # another's
    assert "velocity.json' exists and is slr-eval velocity's" in capsys.readouterr().err
    assert not [p for p in out.iterdir() if p.name.startswith(".staging")]


def test_a_stop_signal_leaves_no_report_half_written(checkpoint, tmp_path):
    out = tmp_path / "eval"
    proc = subprocess.Popen([sys.executable, "-m", "slr_warp.cli.evaluate", "velocity", str(checkpoint), *VELOCITY,
                             "--commands-per-env", "50", "--out-dir", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        while not (out.is_dir() and any(p.name.startswith(".staging") for p in out.iterdir())):
            assert proc.poll() is None, proc.communicate()  # the evaluation starts once its outputs are staged
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and err.strip().splitlines()[-1] == "slr-eval: stopped", err
    assert "Traceback" not in err and not out.exists()  # no report, no staging folder, not the folder it made


def test_the_terrain_cli_replaces_only_its_own_files(tmp_path, capsys):
    pytest.importorskip("pxr")
    from slr_warp.terrains.cli import main as terrain_main

    scene = tmp_path / "scene.usda"
    args = [str(scene), "--preset", "flat", "--levels", "1", "--columns", "1"]
    assert terrain_main(args) == 0 and scene.stat().st_size > 0
    assert terrain_main(args + ["--seed", "3"]) == 0  # its own file again
    user = tmp_path / "mine.png"
    user.write_bytes(b"a picture of the user's")
    with pytest.raises(SystemExit) as exit_info:
        terrain_main(args + ["--preview", str(user)])
    assert exit_info.value.code == 2 and "exists and is not written by slr-terrain" in capsys.readouterr().err
    assert user.read_bytes() == b"a picture of the user's"


def test_the_benchmark_refuses_a_json_it_did_not_write(tmp_path, capsys):
    from slr_warp.tools import bench

    config = tmp_path / "config.json"
    config.write_text("{}")
    with pytest.raises(SystemExit) as exit_info:
        bench.main(["--device", "cpu", "--json", str(config)])
    assert exit_info.value.code == 2 and "exists and is not written by python -m slr_warp.tools.bench" in (
        capsys.readouterr().err)
    assert config.read_text() == "{}"

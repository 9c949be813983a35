"""Data-parallel training with torchrun on CPU processes (gloo): ranks stay in sync."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def torchrun(args, tmp_path, timeout=900):
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", *args]
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)


def test_two_ranks_stay_in_sync_and_only_rank_zero_writes(tmp_path):
    log_dir, result = tmp_path / "run", tmp_path / "result.json"
    proc = torchrun([str(ROOT / "tests" / "distributed_worker.py"), str(log_dir), str(result)], tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    r = json.loads(result.read_text())
    assert r["world_size"] == 2
    assert r["start_equal"], "rank 0's parameters are broadcast at start"
    assert r["changed"], "the update changed the parameters"
    assert r["after_equal"], "averaged gradients keep the ranks identical"
    assert r["obs_differ"], "env seeds differ per rank"
    assert len(list(log_dir.glob("events.out.tfevents.*"))) == 1
    assert [p.name for p in log_dir.glob("model_*.pt")] == ["model_1.pt"]


def test_train_cli_under_torchrun(tmp_path):
    log_dir = tmp_path / "cli"
    proc = torchrun(["train_slr.py", "--device", "cpu", "--num-envs", "2", "--max-iterations", "1",
                     "--terrain", "plane", "--log-dir", str(log_dir)], tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "x 2 processes" in proc.stdout
    assert (log_dir / "model_1.pt").is_file()
    assert len(list(log_dir.glob("events.out.tfevents.*"))) == 1

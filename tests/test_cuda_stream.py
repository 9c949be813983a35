"""``env.cuda_stream``: which stream Warp and torch share (a CUDA-only effect; on CPU the option
is validated, saved and recorded, and changes nothing)."""

import dataclasses
import json

import pytest

from slr_warp.runners.overrides import OverrideError, apply_overrides
from slr_warp.cli.train import main as train_main
from slr_warp.envs.config import CUDA_STREAMS, go2_env, validate
from slr_warp.envs.device import share_stream_with_torch
from slr_warp.runners.config import train_config


def test_the_default_is_warps_stream_and_a_bad_name_is_a_clear_error():
    cfg = go2_env(num_envs=2)
    assert cfg.cuda_stream == "blocking" and CUDA_STREAMS == ("blocking", "non_blocking")
    validate(dataclasses.replace(cfg, cuda_stream="non_blocking"))
    with pytest.raises(ValueError, match="cuda_stream must be one of blocking, non_blocking, got 'legacy'"):
        validate(dataclasses.replace(cfg, cuda_stream="legacy"))
    with pytest.raises(ValueError, match="unknown CUDA stream kind 'legacy'"):
        share_stream_with_torch("cpu", "legacy")
    share_stream_with_torch("cpu", "non_blocking")  # CPU: nothing to share


def test_set_reads_the_choices():
    cfg = train_config("slr", num_envs=2)
    apply_overrides(cfg, ["env.cuda_stream=non_blocking"])
    assert cfg.env.cuda_stream == "non_blocking"
    with pytest.raises(OverrideError, match="'legacy' is not one of blocking, non_blocking"):
        apply_overrides(train_config("slr", num_envs=2), ["env.cuda_stream=legacy"])


def test_a_run_may_resume_on_the_other_stream(tmp_path):
    # the stream orders the same work: it changes no result, so a resumed run may switch it
    run = tmp_path / "run"
    base = ["--device", "cpu", "--num-envs", "2", "--terrain", "plane"]
    assert train_main(base + ["--max-iterations", "1", "--log-dir", str(run), "--set", "env.cuda_stream=non_blocking"]) == 0
    assert json.loads((run / "config.json").read_text())["env"]["cuda_stream"] == "non_blocking"
    assert train_main(base + ["--max-iterations", "2", "--resume", str(run / "model_1.pt")]) == 0


def test_bench_records_the_stream_in_every_row(tmp_path, capsys):
    from slr_warp.tools.bench import main as bench_main

    out = tmp_path / "sweep.json"
    assert bench_main(["--device", "cpu", "--num-envs", "2", "--terrain", "plane", "--steps", "2",
                       "--solver-sweep", "10,20", "--cuda-stream", "non_blocking", "--json", str(out)]) == 0
    (row,) = json.loads(out.read_text())["solver_sweep"]
    assert row["cuda_stream"] == "non_blocking" and row["foot_contact"] == "prism" and row["non_colliding"] == []
    assert "CUDA stream: non_blocking" in capsys.readouterr().out

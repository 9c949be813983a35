"""The CUDA-graph capture probe: its parts are the policy step's, and it refuses a CPU device."""

import pytest
import torch

from slr_warp.tools.capture_probe import main, probe_parts
from slr_warp.envs.factory import make_env
from slr_warp.runners.config import train_config
from slr_warp.runners.on_policy_runner import OnPolicyRunner


def test_parts_run_eagerly_and_end_with_the_runners_policy_step(tmp_path):
    cfg = train_config("slr", num_envs=3, terrain="plane")
    runner = OnPolicyRunner(make_env(cfg, "cpu"), cfg, log_dir=str(tmp_path))
    parts = probe_parts(runner)
    names = [p[0] for p in parts]
    # the parts that draw random numbers come after every part that does not
    first_random = names.index("randn")
    assert set(names[:first_random]) == {"torch_op_on_env_view", "policy_inputs", "actor", "critic"}
    assert names[-3:] == ["policy_step", "policy_step_relaxed", "policy_step_side_stream"]
    assert parts[-2][3] == "relaxed" and parts[-1][4] and not any(p[4] for p in parts[:-1])
    outputs = {}
    for name, fn, context, _, _ in parts:
        with context():
            outputs[name] = fn()
    assert outputs["actor"].shape == (3, 12) and outputs["critic"].shape == (3, 1)
    step, _ = outputs["policy_step"]
    eager, _ = runner.policy_step()
    # the probed actor is the policy's: its output is the policy step's Gaussian mean
    torch.testing.assert_close(outputs["actor"], eager.mean)
    torch.testing.assert_close(outputs["act_no_grad"].mean, eager.mean)
    assert step.actions.shape == (3, 12)


def test_cpu_device_is_a_clear_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--device", "cpu"])
    assert exc.value.code == 2
    assert "needs a CUDA device" in capsys.readouterr().err

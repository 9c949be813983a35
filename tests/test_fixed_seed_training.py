"""A fixed-seed 3-iteration CPU training reproduces numbers recorded from an earlier tree.

Restructuring the env, its kernels or the learning code must not change what a run computes:
the rollout rewards, every logged loss and the final weights are compared with
``data/fixed_seed_training.json``. ``python tests/test_fixed_seed_training.py --record`` writes that
file anew, which is only right after a change that is meant to alter the numbers.

The comparison is exact, so it runs where torch's CPU kernels take the recording's code paths
(the same ``torch.backends.cpu.get_cpu_capability()``); on another instruction set the last bits
differ, contact events can flip within the 24 steps, and the test is skipped.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import torch

DATA = Path(__file__).with_name("data") / "fixed_seed_training.json"


def run_three_iterations(log_dir: Path) -> dict:
    from slr_warp.envs.factory import make_env
    from slr_warp.runners.config import train_config
    from slr_warp.runners.on_policy_runner import OnPolicyRunner

    cfg = train_config("slr", num_envs=4, seed=7)  # rough terrain, table A2 randomisation
    cfg.algorithm.ppo.num_steps_per_env = 8
    cfg.runner.save_interval = 100
    torch.manual_seed(cfg.seed)
    runner = OnPolicyRunner(make_env(cfg, "cpu"), cfg, log_dir)
    rewards = []

    def record_rewards(r, scalars):
        rewards.append(r.storage.rewards.double().flatten().tolist())
        return False

    history = runner.learn(3, after_iteration=record_rewards)
    scalars = [{k: float(v) for k, v in s.items() if not k.startswith("perf/")} for s in history]
    weights = {name: float(p.detach().double().abs().sum()) for name, p in runner.alg.policy.named_parameters()}
    return {"capability": torch.backends.cpu.get_cpu_capability(), "rewards": rewards, "scalars": scalars,
            "weights_abs_sum": weights}


def test_three_iterations_match_the_recorded_numbers(tmp_path):
    recorded = json.loads(DATA.read_text())
    if torch.backends.cpu.get_cpu_capability() != recorded["capability"]:
        pytest.skip(f"recorded with torch's {recorded['capability']} CPU kernels; this machine runs "
                    f"{torch.backends.cpu.get_cpu_capability()}")
    now = run_three_iterations(tmp_path / "run")

    def same(a, b):
        return a == b

    assert len(now["rewards"]) == len(recorded["rewards"]) == 3
    for it, (a, b) in enumerate(zip(now["rewards"], recorded["rewards"])):
        assert len(a) == len(b) and all(same(x, y) for x, y in zip(a, b)), f"rollout rewards of iteration {it + 1}"
    for it, (a, b) in enumerate(zip(now["scalars"], recorded["scalars"])):
        assert set(a) == set(b), f"logged keys of iteration {it + 1}"
        for key in b:
            assert same(a[key], b[key]), f"{key} of iteration {it + 1}: {a[key]!r} != {b[key]!r}"
    assert set(now["weights_abs_sum"]) == set(recorded["weights_abs_sum"])
    for name, value in recorded["weights_abs_sum"].items():
        assert same(now["weights_abs_sum"][name], value), name


if __name__ == "__main__" and "--record" in sys.argv:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        DATA.parent.mkdir(exist_ok=True)
        DATA.write_text(json.dumps(run_three_iterations(Path(tmp)), indent=1) + "\n")
    print(f"wrote {DATA}")

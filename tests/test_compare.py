"""The comparison command: two methods x two seeds, one table, one plot."""

import json

import pytest

from slr_warp.cli.compare import final_value, main, mean_std


def test_final_value_and_spread_by_hand():
    history = [{"episode/reward": v} for v in (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0)] + [{}]
    assert final_value(history, "episode/reward", 0.2) == pytest.approx(9.5)  # mean of 9 and 10
    assert final_value(history, "terrain/mean_level", 0.2) is None
    assert mean_std([1.0, 3.0, None]) == (2.0, 1.0)


def test_compare_two_methods_two_seeds(tmp_path):
    out = tmp_path / "cmp"
    code = main(["--algos", "slr", "ppo", "--seeds", "1", "2", "--iterations", "1", "--num-envs", "2",
                 "--device", "cpu", "--terrain", "plane", "--out", str(out), "--steps-per-env", "8",
                 "--eval-envs", "2", "--eval-ranges", "1.0", "--hold-s", "0.2", "--settle-s", "0.1",
                 "--commands-per-env", "1"])
    assert code == 0
    report = json.loads((out / "comparison.json").read_text())
    assert set(report["methods"]) == {"slr", "ppo"}
    for algo, entry in report["methods"].items():
        assert len(entry["checkpoints"]) == 2
        # the table's figures are the mean and spread of the two seeds' own runs (1 eval seed each),
        # and an untrained policy cannot track exactly
        runs = entry["velocity"]["results"]["[-1, 1]"]["runs"]
        assert [r["checkpoint"] for r in runs] == entry["checkpoints"]
        for key in ("lvte_norm", "lvte_per_component", "avte"):
            values = [r[key] for r in runs]
            assert entry[f"{key} [-1, 1]_mean"] == pytest.approx(sum(values) / 2)
            assert entry[f"{key} [-1, 1]_std"] == pytest.approx(abs(values[0] - values[1]) / 2)
            assert min(values) > 0
        assert entry["lvte_per_component [-1, 1]_mean"] == pytest.approx(entry["lvte_norm [-1, 1]_mean"] / 2)
    for algo in ("slr", "ppo"):
        for seed in (1, 2):
            assert (out / f"{algo}_s{seed}" / "model_1.pt").is_file()
    table = (out / "comparison.md").read_text()
    assert "| slr |" in table and "| ppo |" in table
    assert "| LVTE norm [-1, 1] | LVTE per component [-1, 1] | AVTE [-1, 1] |" in table  # labelled, in order
    assert (out / "curves.png").stat().st_size > 1000


def test_compare_rejects_unknown_methods():
    with pytest.raises(SystemExit):
        main(["--algos", "dreamer"])


def test_a_rollout_too_small_for_the_minibatches_is_refused_at_once(tmp_path, capsys):
    assert main(["--num-envs", "1", "--steps-per-env", "2", "--device", "cpu", "--out", str(tmp_path / "c")]) == 2
    assert "a rollout of 2 samples (--num-envs x algorithm.ppo.num_steps_per_env) cannot fill 4 minibatches" in (
        capsys.readouterr().err)
    assert not (tmp_path / "c").exists()


def test_a_stop_signal_ends_the_whole_comparison_without_a_table(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "cmp"
    proc = subprocess.Popen(
        [sys.executable, "-m", "slr_warp.cli.compare", "--algos", "ppo", "slr", "--seeds", "1", "--iterations",
         "100000", "--num-envs", "2", "--device", "cpu", "--terrain", "plane", "--out", str(out),
         "--steps-per-env", "8"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 240
        while not list((out / "ppo_s1").glob("events.out.tfevents.*")):  # the first run is training
            assert proc.poll() is None and time.time() < deadline, proc.communicate()
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)  # the run has logged its first iteration: training is under way
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "stopped during ppo seed 1" in stderr and "no comparison written" in stderr
    assert not (out / "comparison.json").exists() and not (out / "slr_s1").exists()
    assert list((out / "ppo_s1").glob("model_*.pt"))  # the stopped run kept its boundary checkpoint
    assert "[ppo seed 1] training" in stdout and "Warp" not in stdout

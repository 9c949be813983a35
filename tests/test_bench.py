"""The benchmark command runs on the CPU with tiny sizes and writes its table and JSON."""

import json

from slr_warp.bench import main


def test_benchmark_on_cpu_writes_json_and_table(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["--device", "cpu", "--num-envs", "2", "--terrain", "plane", "--steps", "3", "--iterations", "1",
                 "--json", str(out)]) == 0
    results = json.loads(out.read_text())
    assert results["device"].startswith("CPU")
    (run,) = results["runs"]
    for key in ("physics_steps_per_s", "env_steps_per_s_graph", "env_steps_per_s_eager", "rollout_steps_per_s",
                "train_steps_per_s", "collection_s_per_iteration", "learning_s_per_iteration"):
        assert run[key] > 0, key
    table = capsys.readouterr().out
    assert "Device: CPU" in table
    (row,) = [line for line in table.splitlines() if line.startswith("| plane | 2 |")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[7] == "-" and cells[-1] == "-"  # graph-captured policy and GPU memory: CUDA only


def test_profile_split_knows_the_env_layer_kernels():
    from slr_warp.bench import project_kernel_names

    names = project_kernel_names()
    # the PD law (run every substep) and the fused reward kernel belong to the env layer
    assert {"pd_torque_kernel", "compute_rewards", "observation_kernel"} <= names
    assert not any(n.startswith("mjw") for n in names)

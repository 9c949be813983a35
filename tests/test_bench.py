"""The benchmark command runs on the CPU with tiny sizes and writes its table and JSON."""

import json

from slr_warp.tools.bench import main


def test_benchmark_on_cpu_writes_json_and_table(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["--device", "cpu", "--num-envs", "2", "--terrain", "plane", "--steps", "3", "--iterations", "1",
                 "--captured", "update", "--json", str(out)]) == 0
    results = json.loads(out.read_text())
    assert results["device"].startswith("CPU")
    (run,) = results["runs"]
    # on CPU nothing is captured, whichever is asked for: no captured figure and no error key
    assert not any("captured" in k for k in run)
    for key in ("physics_steps_per_s", "env_steps_per_s_graph", "env_steps_per_s_eager", "rollout_steps_per_s",
                "train_steps_per_s", "collection_s_per_iteration", "learning_s_per_iteration"):
        assert run[key] > 0, key
    table = capsys.readouterr().out
    assert "Device: CPU" in table
    (row,) = [line for line in table.splitlines() if line.startswith("| plane | 2 |")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[7] == "-" and cells[-2] == "-" and cells[-1] == "-"  # graph-captured policy/update, GPU memory: CUDA only


def test_profile_split_knows_the_env_layer_kernels():
    from slr_warp.tools.throughput import project_kernel_names

    names = project_kernel_names()
    # the PD law (run every substep) and the fused reward kernel belong to the env layer
    assert {"pd_torque_kernel", "compute_rewards", "observation_kernel"} <= names
    assert not any(n.startswith("mjw") for n in names)
    # the collision hooks run inside the solver step, timed with the physics
    assert not {"clamp_contact_depth_kernel", "foot_hfield_contact_kernel"} & names


def test_solver_sweep_restores_the_caps_and_reports_iterations(tmp_path, capsys):
    import pytest

    from slr_warp.tools.throughput import solver_sweep

    runs = solver_sweep(4, "cpu", 2, "plane", [(10, 20), (1, 3), (10, 20, 4)])
    assert [(r["iterations"], r["ls_iterations"], r["ccd_iterations"]) for r in runs] == [
        (10, 20, 35), (1, 3, 35), (10, 20, 4)]  # 35: MuJoCo's default CCD cap, kept unless given
    for r in runs:
        assert r["physics_steps_per_s"] > 0
        # no world can take more iterations than its cap, and at cap 1 every world stops there
        assert 0 < r["solver_niter_mean"] <= r["solver_niter_max"] <= r["iterations"]
        # landed robots stand on the plane: at least the four feet touch it in every world
        assert 4.0 <= r["contacts_per_world"] <= 32.0
    assert runs[1]["solver_niter_max"] == 1 and runs[1]["share_at_cap"] == 1.0
    for bad in ("10", "10,20,8,1", "10,x", "10,20,0"):
        with pytest.raises(SystemExit) as exit_info:
            main(["--device", "cpu", "--solver-sweep", bad])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert "error: --solver-sweep" in err and repr(bad) in err, err
    out = tmp_path / "sweep.json"
    assert main(["--device", "cpu", "--num-envs", "2", "--steps", "2", "--solver-sweep", "3,6", "2,4,8",
                 "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["solver_sweep"]
    assert [(r["iterations"], r["ls_iterations"], r["ccd_iterations"]) for r in rows] == [(3, 6, 35), (2, 4, 8)]
    assert "| ccd_iterations |" in capsys.readouterr().out


def test_captured_timings_are_chosen_by_name(capsys):
    import pytest

    with pytest.raises(SystemExit):
        main(["--device", "cpu", "--captured", "graph"])
    assert "invalid choice: 'graph'" in capsys.readouterr().err
    from slr_warp.tools.throughput import bench_one

    with pytest.raises(ValueError, match="use some of policy, update"):
        bench_one(2, "cpu", 2, 1, "plane", "slr", graphs=("graph",))

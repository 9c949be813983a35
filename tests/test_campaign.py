"""slr-campaign: budgeted calls that continue one campaign, and its summary."""

import dataclasses
import json

import pytest
import torch
from rich.console import Console

from slr_warp.campaign import steps
from slr_warp.campaign.plans import PLANS, plan_from_dict, plan_problems, smoke
from slr_warp.campaign.state import CampaignState, PlanMismatch, RunDir
from slr_warp.cli.campaign import main
from slr_warp.evaluation.velocity import sample_commands
from slr_warp.runners.checkpoint import checkpoints_by_iteration as checkpoints


class _SpentAt(steps.Budget):
    """A budget that runs out once the training run holds the checkpoint of ``iteration``."""

    def __init__(self, train_dir, iteration):
        super().__init__(3600.0)
        self.train_dir, self.iteration = train_dir, iteration

    def fits(self, seconds):
        return max(checkpoints(self.train_dir), default=0) < self.iteration


def _context(state, budget):
    return steps.StepContext(state, "cpu", budget, Console(quiet=True))


def _model_weights(path):
    state = torch.load(path, weights_only=True)
    return state["algorithm"]["model"]


def test_plans_round_trip_and_are_checked():
    for make in PLANS.values():
        plan = make()
        assert plan_from_dict(json.loads(json.dumps(dataclasses.asdict(plan)))) == plan
        assert plan_problems(plan) == []
    assert PLANS["paper"]().num_envs == 4096 and PLANS["paper"]().train_options == {}
    bad = dataclasses.replace(smoke(), save_interval=3, quick_eval_interval=4)
    assert "multiple of save_interval" in plan_problems(bad)[0]
    with pytest.raises(ValueError, match="unknown plan fields"):
        plan_from_dict({**dataclasses.asdict(smoke()), "learning_rate": 1.0})
    # a campaign.json of an older version keeps the training run's flags: the same plan
    for make, flags in ((PLANS["released"], ["--control", "released", "--randomization", "released"]),
                        (smoke, ["--set", "algorithm.ppo.num_steps_per_env=8"])):
        saved = {k: v for k, v in json.loads(json.dumps(dataclasses.asdict(make()))).items() if k != "train_options"}
        assert plan_from_dict({**saved, "train_args": flags}) == make()
    # every build_config setting a plan does not fix itself is an option: the network sizes too
    released_arch = dataclasses.replace(smoke(), train_options={"arch": "released"})
    assert plan_problems(released_arch) == []
    assert released_arch.train_config().algorithm.network.encoder_hidden_dims == (256, 128, 64)
    assert released_arch.train_command("cpu")[:2] == ["--arch", "released"]
    unknown = dataclasses.replace(smoke(), train_options={"learning_rate": 1e-3})
    assert "unknown options learning_rate" in plan_problems(unknown)[0]
    wrong = plan_from_dict({**json.loads(json.dumps(dataclasses.asdict(smoke()))), "iterations": "many"})
    assert plan_problems(wrong) == ["iterations must be a whole number, got 'many'"]


def test_training_stops_at_an_iteration_boundary_and_the_next_call_continues_it(tmp_path):
    plan = dataclasses.replace(smoke(), bench=())
    split = CampaignState.open(RunDir(tmp_path / "split"), plan)
    split.begin_call(device="cpu")
    assert steps.train(_context(split, _SpentAt(split.run_dir.train, 2))) == "budget"
    assert sorted(checkpoints(split.run_dir.train)) == [1, 2]
    assert sorted(split.quick_evals) == [2]  # the iteration-2 evaluation ran before the stop
    again = CampaignState.open(RunDir(tmp_path / "split"), None)
    again.begin_call(device="cpu")
    assert steps.train(_context(again, steps.Budget(3600.0))) == "done"
    assert sorted(checkpoints(again.run_dir.train)) == [1, 2, 3, 4]
    assert sorted(again.quick_evals) == [2, 4]
    assert [c["iterations"] for c in again.data["calls"]] == [[0, 2], [2, 4]]
    # the same campaign in one call: the split one continued the very same run
    whole = CampaignState.open(RunDir(tmp_path / "whole"), plan)
    whole.begin_call(device="cpu")
    assert steps.train(_context(whole, steps.Budget(3600.0))) == "done"
    a = _model_weights(again.run_dir.train / "model_4.pt")
    b = _model_weights(whole.run_dir.train / "model_4.pt")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    # a quick evaluation is RNG-neutral and reproducible: both runs measured the same
    assert again.quick_evals[4]["lvte_norm"] == pytest.approx(whole.quick_evals[4]["lvte_norm"])
    q = again.quick_evals[2]
    assert q["standing_lvte_norm"] > 0 and q["lvte_norm"] > 0
    assert q["lvte_per_component"] == pytest.approx(q["lvte_norm"] / 2)


def test_budgeted_calls_continue_the_campaign_and_a_finished_one_has_nothing_pending(tmp_path, capsys):
    run = tmp_path / "c"
    args = [str(run), "--device", "cpu"]
    # the first call's budget holds no step: nothing starts, and it says what waits
    assert main([*args, "--plan", "smoke", "--budget-s", "12", "--reserve-s", "10"]) == 0
    assert "benchmark waits" in capsys.readouterr().out
    assert not checkpoints(run / "train")
    assert main([*args, "--budget-s", "900"]) == 0
    out = capsys.readouterr().out
    assert "campaign complete" in out
    summary = json.loads((run / "summary.json").read_text())
    for key in ("card", "commit", "plan", "seed", "num_envs", "iterations", "env_steps_per_s", "terrain_level",
                "velocity"):
        assert key in summary
    assert summary["plan"] == "smoke" and summary["iterations"] == 4 and summary["calls"] == 2
    assert summary["env_steps_per_s"] > 0
    assert set(summary["velocity"]) == {"1", "2"}
    velocity = json.loads((run / "results" / "velocity.json").read_text())
    for key, limit in (("1", 1.0), ("2", 2.0)):
        v = summary["velocity"][key]
        assert v["source"] == "final evaluation" and v["iteration"] == 4
        assert v["lvte_norm"] == velocity["results"][f"[-{limit:g}, {limit:g}]"]["lvte_norm_mean"]
        assert v["lvte_per_component"] == pytest.approx(v["lvte_norm"] / 2)
        metrics = velocity["results"][f"[-{limit:g}, {limit:g}]"]
        if metrics["fall_rate"] == 0:  # every env measured the same samples: standing still is the
            c = sample_commands(2, 1, limit, seed=1).double()  # mean command energy, by hand
            assert v["standing_lvte_norm"] == pytest.approx(float((c[..., :2] ** 2).sum(-1).mean()))
            assert v["standing_avte"] == pytest.approx(float((c[..., 2] ** 2).mean()))
    assert [q["iteration"] for q in summary["quick_eval"]] == [2, 4]
    assert set(summary["steps"].values()) == {"done"}
    results = run / "results"
    for name in ("summary.json", "summary.md", "campaign.json", "bench_plane.json", "velocity.md", "terrain.json",
                 "latent_tsne.png", "training_curves.png", "train/config.json"):
        assert (results / name).is_file(), name
    assert list((results / "train").glob("events.out.tfevents.*"))
    assert not list(results.rglob("*.pt")) and not list(results.rglob("*.onnx"))  # small files only
    assert (run / "exported" / "policy.onnx").is_file()
    lines = (run / "summary.md").read_text().splitlines()
    header = next(line for line in lines if line.startswith("| command range |"))
    assert header.split("|")[2:4] == [" LVTE norm ", " LVTE per component "]  # both conventions, labelled
    row = next(line for line in lines if line.startswith("| [-2, 2] |"))
    lvte, per_component = (float(c) for c in row.split("|")[2:4])
    assert per_component == pytest.approx(lvte / 2.0, abs=2e-3)
    assert lvte == pytest.approx(summary["velocity"]["2"]["lvte_norm"], abs=1e-3)
    # a third call finds nothing to do
    assert main([*args, "--budget-s", "60"]) == 0
    assert "nothing pending" in capsys.readouterr().out
    assert json.loads((run / "summary.json").read_text())["calls"] == 3


def test_a_campaign_refuses_another_plan_and_bad_input(tmp_path, capsys):
    run = tmp_path / "c"
    state = CampaignState.open(RunDir(run), smoke())
    state.save()
    assert main([str(run), "--plan", "released", "--budget-s", "60", "--device", "cpu"]) == 2
    assert "holds a campaign with name 'smoke'" in capsys.readouterr().err
    assert main([str(run), "--seed", "7", "--budget-s", "60", "--device", "cpu"]) == 2
    assert "--seed 7 differs" in capsys.readouterr().err
    assert main([str(run), "--iterations", "2", "--budget-s", "60", "--device", "cpu"]) == 2
    assert "can only be made longer" in capsys.readouterr().err
    assert main([str(tmp_path / "new"), "--budget-s", "0"]) == 2
    assert "--budget-s must be > 0" in capsys.readouterr().err
    assert main([str(tmp_path / "new"), "--budget-s", "5", "--reserve-s", "9"]) == 2
    assert "--reserve-s (9) must be below" in capsys.readouterr().err
    with pytest.raises(PlanMismatch, match="holds no campaign yet"):
        CampaignState.open(RunDir(tmp_path / "empty"), None)
    longer = CampaignState.open(RunDir(run), None, extend_to=8)
    assert longer.plan.iterations == 8 and longer.plan.name == "smoke"


def test_no_bench_shapes_only_a_new_campaign(tmp_path, capsys):
    from slr_warp.cli.campaign import _asked_plan, build_parser

    args = build_parser().parse_args([str(tmp_path / "n"), "--budget-s", "5", "--plan", "released", "--no-bench"])
    plan = _asked_plan(args)
    assert plan.bench == () and plan.name == "released" and plan.train_options == PLANS["released"]().train_options
    run = tmp_path / "c"
    CampaignState.open(RunDir(run), smoke()).save()
    assert main([str(run), "--no-bench", "--budget-s", "60", "--device", "cpu"]) == 2
    assert "--no-bench only shapes a new campaign" in capsys.readouterr().err


def test_a_stop_signal_cuts_a_running_benchmark_which_waits_for_the_next_call(tmp_path, monkeypatch):
    import signal
    import subprocess

    state = CampaignState.open(RunDir(tmp_path / "camp"), smoke())
    ctx = _context(state, steps.Budget(3600.0))
    started = subprocess.Popen

    def start_then_stop(*args, **kwargs):  # the signal comes once the benchmark's process exists: an event, not a time
        child = started(*args, **kwargs)
        ctx.stop.signum = signal.SIGINT  # as the deferred handler records it
        return child

    monkeypatch.setattr(steps.subprocess, "Popen", start_then_stop)
    assert steps.bench(ctx, "plane", "none")  # it ran (and was cut): the caller then sees the stop
    monkeypatch.undo()
    record = state.step("bench_plane")
    assert record["status"] == "pending" and record["error"] == "stopped by a signal"
    assert record.get("attempts", 0) == 0  # a cut run is not a failed attempt
    assert not (state.run_dir.results / "bench_plane.json").exists()
    # the next call runs it to the end
    ctx = _context(state, steps.Budget(3600.0))
    assert steps.bench(ctx, "plane", "none")
    assert state.step("bench_plane")["status"] == "done" and (state.run_dir.results / "bench_plane.json").is_file()


def test_a_campaign_state_of_the_wrong_shape_or_a_damaged_checkpoint_is_one_line(tmp_path, capsys):
    from test_checkpoint_integrity import _flip_inside_a_tensor
    from test_runner import one_iteration_checkpoint

    run = tmp_path / "c"
    args = [str(run), "--budget-s", "60", "--device", "cpu"]
    run.mkdir()
    good = json.loads(json.dumps({"plan": dataclasses.asdict(smoke()), "steps": {}, "quick_eval": {}, "durations": {},
                                  "calls": []}))
    for wrong, told in (({**good, "steps": []}, "'steps' is list, not a dict"),
                        ({k: v for k, v in good.items() if k != "calls"}, "'calls' is missing, not a list"),
                        ({**good, "steps": {"velocity": {"seconds": 3}}}, "step 'velocity' has no status"),
                        ({**good, "plan": {**good["plan"], "iterations": "many"}}, "iterations must be a whole number"),
                        ([1, 2], "it holds a list")):
        (run / "campaign.json").write_text(json.dumps(wrong))
        assert main(args) == 2
        err = capsys.readouterr().err
        assert "is not a readable campaign state" in err and told in err and len(err.strip().splitlines()) == 1, err
    (run / "campaign.json").write_text(json.dumps(good))
    one_iteration_checkpoint(run / "train", "ppo")
    _flip_inside_a_tensor(run / "train" / "model_1.pt", run / "train" / "model_2.pt")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "the training run cannot continue: " in err and "model_2.pt' is damaged" in err
    assert "move model_2.pt out of" in err and "(the one before is model_1.pt)" in err and len(err.splitlines()) == 1


def test_a_call_that_crashes_or_fails_is_recorded_so(tmp_path, capsys, monkeypatch):
    from slr_warp.campaign.run import run_campaign
    from slr_warp.runners.checkpoint import CheckpointError

    plan = dataclasses.replace(smoke(), bench=())
    state = CampaignState.open(RunDir(tmp_path / "c"), plan)

    def crash(ctx):
        raise RuntimeError("a bug")

    monkeypatch.setattr(steps, "train", crash)
    with pytest.raises(RuntimeError, match="a bug"):  # a bug keeps its traceback, and the call says it crashed
        run_campaign(state, "cpu", steps.Budget(3600.0), Console(quiet=True))
    saved = json.loads((tmp_path / "c" / "campaign.json").read_text())
    assert saved["calls"][-1]["outcome"] == "crashed: RuntimeError: a bug"

    def damaged(ctx):
        raise CheckpointError("'model_4.pt' is damaged: its record data/3 does not match its stored checksum")

    monkeypatch.setattr(steps, "train", damaged)
    assert run_campaign(state, "cpu", steps.Budget(3600.0), Console(quiet=True)) == 1
    assert capsys.readouterr().err.strip() == (
        "error: 'model_4.pt' is damaged: its record data/3 does not match its stored checksum")
    saved = json.loads((tmp_path / "c" / "campaign.json").read_text())
    assert saved["calls"][-1]["outcome"].startswith("failed: 'model_4.pt' is damaged")
    assert "nothing pending" not in [call["outcome"] for call in saved["calls"]]


def test_two_calls_on_one_campaign_the_second_is_refused(tmp_path, capsys):
    from test_run_folder import _hold_lock

    run = tmp_path / "c"
    CampaignState.open(RunDir(run), smoke()).save()
    holder = _hold_lock(run)
    try:
        assert main([str(run), "--budget-s", "60", "--device", "cpu"]) == 2
        assert f"the campaign {run} is in use by process {holder.pid}" in capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()


def test_the_campaigns_training_folder_is_locked_while_it_trains(tmp_path):
    from slr_warp.runners.run_folder import FolderInUse
    from test_run_folder import _hold_lock

    state = CampaignState.open(RunDir(tmp_path / "c"), dataclasses.replace(smoke(), bench=()))
    state.begin_call(device="cpu")
    holder = _hold_lock(state.run_dir.train)  # e.g. a train_slr.py --resume into RUN_DIR/train
    try:
        with pytest.raises(FolderInUse, match=f"the campaign's training run .* is in use by process {holder.pid}"):
            steps.train(_context(state, steps.Budget(3600.0)))
    finally:
        holder.kill()
        holder.wait()
    assert not checkpoints(state.run_dir.train)


def test_a_campaign_written_before_lvte_was_labelled_reads_with_the_labels(tmp_path):
    from slr_warp.campaign.summary import markdown, summarize

    state = CampaignState.open(RunDir(tmp_path / "old"), smoke())
    state.record_quick_eval(2, {"iteration": 2, "range": 1.0, "lvte": 0.5, "avte": 0.3, "standing_lvte": 0.66,
                                "standing_avte": 0.33, "fall_rate": 0.0, "seconds": 1.0})
    again = CampaignState.open(RunDir(tmp_path / "old"), None)
    assert again.quick_evals[2] == {"iteration": 2, "range": 1.0, "lvte_norm": 0.5, "lvte_per_component": 0.25,
                                    "avte": 0.3, "standing_lvte_norm": 0.66, "standing_avte": 0.33,
                                    "fall_rate": 0.0, "seconds": 1.0}
    report = markdown(summarize(again, "CPU", None))
    assert "| 2 | 0.500 | 0.250 | 0.660 | 0.300 | 0.330 | 0.000 |" in report


def test_a_final_evaluation_without_a_valid_sample_in_a_range_still_summarises(tmp_path):
    import json

    from slr_warp.campaign.summary import markdown, summarize

    state = CampaignState.open(RunDir(tmp_path / "c"), smoke())
    state.run_dir.results.mkdir(parents=True, exist_ok=True)
    # [-1, 1] from before LVTE was labelled (lvte_mean: the norm); [-2, 2] had no valid sample (NaN -> null)
    (state.run_dir.results / "velocity.json").write_text(json.dumps({"results": {
        "[-1, 1]": {"lvte_mean": 0.4, "avte_mean": 0.3}, "[-2, 2]": {"lvte_norm_mean": None, "avte_mean": None}}}))
    state.record_step("velocity", "done", 1.0, iteration=5)
    velocity = summarize(state, "CPU", None)["velocity"]
    assert (velocity["1"]["lvte_norm"], velocity["1"]["lvte_per_component"], velocity["1"]["avte"]) == (0.4, 0.2, 0.3)
    assert velocity["2"]["lvte_norm"] is None and velocity["2"]["lvte_per_component"] is None
    report = markdown(summarize(state, "CPU", None))
    assert "| [-1, 1] | 0.400 | 0.200 |" in report and "| [-2, 2] | - | - |" in report

"""The steps of a campaign: benchmark, training with quick evaluations, final evaluations.

Each step checks the time it needs against the call's :class:`Budget` before it starts, records
what it did in the :class:`~slr_warp.campaign.state.CampaignState` and writes its files; a step
that does not fit waits for the next call. Training stops only at an iteration boundary.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console

from slr_warp.campaign.state import CampaignState
from slr_warp.runners.checkpoint import checkpoints_by_iteration as checkpoints
from slr_warp.signals import StopSignal

__all__ = ["Budget", "StepContext", "bench", "complete", "final_steps", "quick_eval", "train"]

QUICK_TAGS = ("lvte_norm", "lvte_per_component", "avte", "standing_lvte_norm", "standing_avte")
"""The quick evaluation's numbers logged to TensorBoard, as ``eval/quick_<key>``."""


@dataclass
class Budget:
    """Seconds a call may take, from ``start`` (``time.monotonic()``), less ``reserve`` kept for
    writing the summary and exiting."""

    seconds: float
    reserve: float = 10.0
    start: float = 0.0

    def __post_init__(self) -> None:
        self.start = self.start or time.monotonic()

    def left(self) -> float:
        """Seconds left for work (the reserve excluded)."""
        return self.seconds - self.reserve - (time.monotonic() - self.start)

    def fits(self, seconds: float) -> bool:
        return self.left() >= seconds


@dataclass
class StepContext:
    """What every step needs: the state, the device, the budget and the console."""

    state: CampaignState
    device: str
    budget: Budget
    console: Console
    stop: StopSignal = field(default_factory=StopSignal)  # once a signal came, no further step starts

    @property
    def plan(self):
        return self.state.plan

    def say(self, text: str) -> None:
        self.console.print(f"[bold cyan]campaign[/bold cyan] {text}", highlight=False)


# ---------------------------------------------------------------------- benchmark
def bench(ctx: StepContext, terrain: str, captured: str) -> bool:
    """``python -m slr_warp.tools.bench --profile`` for one terrain in a subprocess (a failed graph
    capture cannot spoil the training process); False when it did not fit the budget."""
    name = f"bench_{terrain}"
    estimate = ctx.state.estimate("bench")
    if not ctx.budget.fits(estimate):
        ctx.say(f"{name}: needs ~{estimate:.0f} s, {ctx.budget.left():.0f} s left: next call")
        return False
    results = ctx.state.run_dir.results
    results.mkdir(parents=True, exist_ok=True)
    out_json, log = results / f"{name}.json", results / f"{name}.log"
    plan = ctx.plan
    command = [sys.executable, "-m", "slr_warp.tools.bench", "--device", ctx.device, "--num-envs", str(plan.bench_envs),
               "--terrain", terrain, "--algo", plan.algo, "--steps", str(plan.bench_steps),
               "--iterations", str(plan.bench_iterations), "--profile", "--captured", captured,
               "--json", str(out_json)]
    ctx.say(f"{name}: {' '.join(command[1:])}")
    start = time.monotonic()
    attempts = (ctx.state.step(name) or {}).get("attempts", 0) + 1
    with log.open("w") as stream:
        code = _run_until(command, stream, ctx.stop, deadline=start + max(1.0, ctx.budget.left()))
    seconds = time.monotonic() - start
    if code == "stopped":  # a stop signal came: the benchmark is cut and waits for the next call
        ctx.state.record_step(name, "pending", seconds, attempts=attempts - 1, error="stopped by a signal")
        ctx.say(f"[yellow]{name}: stopped after {seconds:.0f} s (pending)[/yellow]")
        return True
    ctx.state.record_duration("bench", seconds)
    if code == 0:
        ctx.state.record_step(name, "done", seconds, json=str(out_json.relative_to(ctx.state.run_dir.root)))
        ctx.say(f"{name}: done in {seconds:.0f} s -> {out_json}")
        return True
    why = "ran past the call's budget" if code is None else f"exit status {code}"
    tail = log.read_text(errors="replace").strip().splitlines()[-3:] if log.is_file() else []
    # a run cut by the budget is tried again once, with the time it took as the estimate
    status = "pending" if code is None and attempts < 2 else "failed"
    ctx.state.record_step(name, status, seconds, attempts=attempts, error=why, log_tail=tail)
    ctx.say(f"[yellow]{name}: {why} after {seconds:.0f} s ({status}); log {log}[/yellow]")
    return code is not None


def _run_until(command: list[str], stream, stop: StopSignal, deadline: float) -> int | str | None:
    """Run ``command`` (its output to ``stream``) in a session of its own, so that a terminal's
    signal reaches only this process; returns its exit status, None past ``deadline``
    (``time.monotonic()``; the command is killed), or "stopped" when ``stop`` saw a signal (the
    command gets SIGINT, and is killed if it has not ended 10 s later)."""
    child = subprocess.Popen(command, stdout=stream, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        while True:
            if stop.signum is not None:
                child.send_signal(signal.SIGINT)
                try:
                    child.wait(timeout=10.0)
                except subprocess.TimeoutExpired:
                    pass
                return "stopped"
            if time.monotonic() > deadline:
                return None
            try:
                return child.wait(timeout=0.2)
            except subprocess.TimeoutExpired:
                pass
    finally:
        if child.poll() is None:  # past the deadline, deaf to SIGINT, or a second signal came
            child.kill()
            child.wait()


# ---------------------------------------------------------------------- quick evaluation
def quick_eval(ctx: StepContext, iteration: int, checkpoint: Path, writer=None) -> dict[str, Any]:
    """LVTE/AVTE of one checkpoint on flat ground, the plan's quick protocol; written to
    ``results/quick_eval/it_N.json``, the state and (with ``writer``) TensorBoard."""
    import torch

    from slr_warp.evaluation.metrics import to_jsonable
    from slr_warp.evaluation.reporting import range_label
    from slr_warp.evaluation.velocity import VelocityProtocol, evaluate_velocity

    plan = ctx.plan
    protocol = VelocityProtocol(num_envs=plan.quick_eval_envs, ranges=(plan.quick_eval_range,), seeds=(1,),
                                commands_per_env=plan.quick_eval_commands, hold_s=plan.quick_eval_hold_s,
                                settle_s=plan.quick_eval_settle_s)
    start = time.monotonic()
    cuda = [torch.device(ctx.device).index or 0] if ctx.device.startswith("cuda") else []
    with torch.random.fork_rng(devices=cuda):  # the training run's random streams stay as they were
        report = evaluate_velocity([checkpoint], protocol, ctx.device)
    seconds = time.monotonic() - start
    metrics = report["results"][range_label(plan.quick_eval_range)]
    result = to_jsonable({"iteration": iteration, "range": plan.quick_eval_range,
                          "lvte_norm": metrics["lvte_norm_mean"],
                          "lvte_per_component": metrics["lvte_per_component_mean"], "avte": metrics["avte_mean"],
                          "standing_lvte_norm": metrics["standing_lvte_norm"],
                          "standing_avte": metrics["standing_avte"], "fall_rate": metrics["fall_rate"],
                          "seconds": round(seconds, 2)})  # NaN (no valid sample) as None
    folder = ctx.state.run_dir.results / "quick_eval"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"it_{iteration:06d}.json").write_text(json.dumps(to_jsonable(report), indent=2) + "\n")
    if writer is not None:
        for key in QUICK_TAGS:
            if result[key] is not None:
                writer.add_scalar(f"eval/quick_{key}", result[key], iteration)
        writer.flush()
    ctx.state.record_duration("quick_eval", seconds)
    ctx.state.record_quick_eval(iteration, result)
    ctx.say(f"quick eval at iteration {iteration}: LVTE norm {_num(result['lvte_norm'])} (standing still "
            f"{_num(result['standing_lvte_norm'])}), AVTE {_num(result['avte'])} (standing still "
            f"{_num(result['standing_avte'])}) on [-{plan.quick_eval_range:g}, {plan.quick_eval_range:g}], "
            f"{seconds:.0f} s")
    return result


def _num(value) -> str:
    return "-" if value is None or value != value else f"{value:.3f}"


def _pending_quick_evals(ctx: StepContext) -> list[tuple[int, Path]]:
    """Quick-evaluation iterations whose checkpoint exists and that have no result yet."""
    done = ctx.state.quick_evals
    every = ctx.plan.quick_eval_interval
    return [(it, path) for it, path in checkpoints(ctx.state.run_dir.train).items()
            if it > 0 and it % every == 0 and it not in done]


# ---------------------------------------------------------------------- training
class _BudgetStop:
    """The runner's ``after_iteration`` hook: quick evaluations at their iterations, and a stop at
    the boundary where the next iteration (with its quick evaluation) no longer fits."""

    def __init__(self, ctx: StepContext):
        self.ctx = ctx
        self.times: list[float] = []
        self.last = time.monotonic()

    def iteration_estimate(self) -> float:
        recent = self.times[1:][-5:] or self.times  # the call's first iteration includes warm-up
        return 1.2 * max(recent)

    def __call__(self, runner, scalars) -> bool:
        now = time.monotonic()
        self.times.append(now - self.last)
        ctx, plan = self.ctx, self.ctx.plan
        ctx.state.record_duration("iteration", self.iteration_estimate() / 1.2)
        if runner.iteration % plan.quick_eval_interval == 0:
            path = runner.log_dir / f"model_{runner.iteration}.pt"
            if not path.is_file():
                runner.save(path)
            try:
                quick_eval(ctx, runner.iteration, path, runner.writer)
            except Exception as exc:  # noqa: BLE001 - an evaluation failure must not end the training run
                error = f"{type(exc).__name__}: {exc}"[:2000]
                ctx.state.record_quick_eval(runner.iteration, {"iteration": runner.iteration, "error": error})
                ctx.say(f"[yellow]quick eval at iteration {runner.iteration} failed: {error}[/yellow]")
        self.last = time.monotonic()
        if ctx.stop.signum is not None:
            return True
        following = runner.iteration + 1
        if following > plan.iterations:
            return False
        need = self.iteration_estimate() + 2.0  # + a checkpoint
        if following % plan.quick_eval_interval == 0:
            need += ctx.state.estimate("quick_eval")
        if not ctx.budget.fits(need):
            ctx.say(f"stopping at iteration {runner.iteration}: the next needs ~{need:.0f} s, "
                    f"{ctx.budget.left():.0f} s left")
            return True
        return False


def train(ctx: StepContext) -> str:
    """Continue the training run to the plan's last iteration, within the budget, holding the
    training folder's lock (a ``train_slr.py`` on the same folder is refused meanwhile).

    Returns "done" (the last iteration is reached), "budget" (stopped for the next call) or
    "stopped" (a stop signal).
    """
    from slr_warp.runners.run_folder import RunLock

    train_dir = ctx.state.run_dir.train
    with RunLock(train_dir, f"the campaign's training run {train_dir}"):
        return _train(ctx)


def _train(ctx: StepContext) -> str:
    import torch

    from slr_warp.envs.factory import make_env
    from slr_warp.runners import checkpoint as ckpt
    from slr_warp.runners.on_policy_runner import OnPolicyRunner

    plan, train_dir = ctx.plan, ctx.state.run_dir.train
    held = checkpoints(train_dir)
    at = max(held) if held else 0
    if at >= plan.iterations and not _pending_quick_evals(ctx):
        return "done"
    setup = ctx.state.estimate("train_setup") if "train_setup" in ctx.state.data["durations"] else 0.0
    first = 2.0 * ctx.state.data["durations"].get("iteration", 0.0)
    if not ctx.budget.fits(setup + first):
        ctx.say(f"training: needs ~{setup + first:.0f} s to build and run an iteration, "
                f"{ctx.budget.left():.0f} s left: next call")
        return "budget"
    cfg = plan.train_config()
    start = time.monotonic()
    state = None
    if held:
        state = ckpt.read(held[at])
        ckpt.check_compatible(state, cfg)
    torch.manual_seed(cfg.seed)
    env = make_env(cfg, ctx.device)
    runner = OnPolicyRunner(env, cfg, train_dir, console=ctx.console)
    if state is not None:
        runner.load(held[at], state)
    ctx.state.record_duration("train_setup", time.monotonic() - start)
    ctx.say(f"training {cfg.algo} on {env.num_envs} envs ({ctx.device}), terrain {cfg.terrain}, iterations "
            f"{runner.iteration}..{plan.iterations} (set-up {time.monotonic() - start:.0f} s)")
    for iteration, path in _pending_quick_evals(ctx):  # a call that stopped between a checkpoint and its eval
        if not ctx.budget.fits(ctx.state.estimate("quick_eval")):
            return "budget"
        quick_eval(ctx, iteration, path, runner.writer)
    if runner.iteration >= plan.iterations:
        return "done"
    hook = _BudgetStop(ctx)
    begin, first_iteration = time.monotonic(), runner.iteration
    runner.learn(plan.iterations - runner.iteration, after_iteration=hook)
    runner.writer.flush()
    ctx.state.data["calls"][-1]["iterations"] = [first_iteration, runner.iteration]
    ctx.state.data["calls"][-1]["training_s"] = round(time.monotonic() - begin, 1)
    ctx.state.save()
    if ctx.stop.signum is not None:
        return "stopped"
    return "done" if runner.iteration >= plan.iterations else "budget"


# ---------------------------------------------------------------------- final evaluations
def _velocity(ctx: StepContext, checkpoint: Path) -> dict[str, Any]:
    from slr_warp.evaluation.reporting import write_report
    from slr_warp.evaluation.velocity import TABLE_TITLE, VelocityProtocol, evaluate_velocity, velocity_table

    p = ctx.plan
    protocol = VelocityProtocol(num_envs=p.final_eval_envs, ranges=p.final_eval_ranges, seeds=p.final_eval_seeds,
                                commands_per_env=p.final_eval_commands, hold_s=p.final_eval_hold_s,
                                settle_s=p.final_eval_settle_s)
    report = evaluate_velocity([checkpoint], protocol, ctx.device)
    table = velocity_table(report)
    write_report(ctx.state.run_dir.results, "velocity", report, table, TABLE_TITLE)
    ctx.console.print(table, highlight=False)
    return {"json": "results/velocity.json"}


def _terrain(ctx: StepContext, checkpoint: Path) -> dict[str, Any]:
    from slr_warp.evaluation.reporting import write_report
    from slr_warp.evaluation.terrain_eval import TerrainProtocol, evaluate_terrain, terrain_table
    from slr_warp.evaluation.terrain_suite import parse_track

    p = ctx.plan
    specs = [parse_track(text) for text in p.terrain_tracks] or None
    report = evaluate_terrain(checkpoint, TerrainProtocol(trials=p.terrain_trials, time_limit_s=p.terrain_time_limit_s),
                              specs, ctx.device)
    table = terrain_table(report)
    write_report(ctx.state.run_dir.results, "terrain", report, table, "Terrain tests")
    return {"json": "results/terrain.json"}


def _latent(ctx: StepContext, checkpoint: Path) -> dict[str, Any]:
    from slr_warp.evaluation.latent import LatentProtocol, analyse_latent

    p = ctx.plan
    protocol = LatentProtocol(num_envs=p.latent_envs, time_limit_s=p.latent_time_limit_s,
                              max_points=p.latent_max_points, perplexity=p.latent_perplexity)
    summary = analyse_latent(checkpoint, protocol, ctx.state.run_dir.latent, ctx.device)
    results = ctx.state.run_dir.results
    shutil.copy2(summary["png"], results / "latent_tsne.png")
    (results / "latent_tsne.json").write_text(json.dumps(summary, indent=2) + "\n")
    return {"png": "results/latent_tsne.png"}


def _curves(ctx: StepContext, checkpoint: Path) -> dict[str, Any]:
    from slr_warp.evaluation.curves import plot_curves, read_run

    tags = ("episode/reward", "terrain/mean_level", "episode/length", "eval/quick_lvte_norm")
    run = read_run(ctx.state.run_dir.train, tags, label=ctx.plan.name)
    tags = tuple(t for t in tags if t in run.series)
    out = ctx.state.run_dir.results / "training_curves.png"
    summary = plot_curves([run], out, tags)
    out.with_suffix(".json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    return {"png": "results/training_curves.png"}


def _export(ctx: StepContext, checkpoint: Path) -> dict[str, Any]:
    from slr_warp.evaluation.loading import load_policy
    from slr_warp.export import export_policy

    policy, cfg = load_policy(checkpoint, "cpu")
    paths = export_policy(policy, cfg.env, ctx.state.run_dir.exported)
    return {"files": sorted(str(Path(p).relative_to(ctx.state.run_dir.root)) for p in paths.values())}


FINAL_STEPS = {"velocity": _velocity, "terrain": _terrain, "latent": _latent, "curves": _curves, "export": _export}
"""The evaluations at the plan's last iteration, in the order they run."""


def final_steps(ctx: StepContext) -> bool:
    """Run the final evaluations not yet done at the last iteration; False when one had to wait
    for the next call. A failure is recorded (with its message) and the next step runs."""
    from slr_warp.evaluation.loading import EvaluationError

    held = checkpoints(ctx.state.run_dir.train)
    last = ctx.plan.iterations
    checkpoint = held.get(last)
    if checkpoint is None:
        return True  # training has not reached it
    for name, run in FINAL_STEPS.items():
        record = ctx.state.step(name)
        if record is not None and record.get("iteration") == last:
            continue
        if ctx.stop.signum is not None:
            return False
        estimate = ctx.state.estimate(name)
        if not ctx.budget.fits(estimate):
            ctx.say(f"{name}: needs ~{estimate:.0f} s, {ctx.budget.left():.0f} s left: next call")
            return False
        ctx.say(f"{name} at iteration {last}...")
        start = time.monotonic()
        try:
            extra = run(ctx, checkpoint)
            status = "done"
        except EvaluationError as exc:  # e.g. a method without a latent
            extra, status = {"reason": str(exc)}, "skipped"
        except Exception as exc:  # noqa: BLE001 - recorded; the remaining evaluations still run
            extra, status = {"error": f"{type(exc).__name__}: {exc}"[:2000]}, "failed"
        seconds = time.monotonic() - start
        ctx.state.record_duration(name, seconds)
        ctx.state.record_step(name, status, seconds, iteration=last, **extra)
        ctx.say(f"{name}: {status} in {seconds:.0f} s" + (f" ({extra.get('error') or extra.get('reason')})"
                                                          if status != "done" else ""))
    return True



def complete(state: CampaignState) -> bool:
    """True when nothing is pending: every benchmark ended, the last iteration is trained and
    quick-evaluated, and every final evaluation ran there."""
    plan = state.plan
    if any((state.step(f"bench_{t}") or {"status": "pending"})["status"] == "pending" for t, _ in plan.bench):
        return False
    held = checkpoints(state.run_dir.train)
    if plan.iterations not in held:
        return False
    done = state.quick_evals
    if any(it % plan.quick_eval_interval == 0 and it not in done for it in held if it > 0):
        return False
    return all((state.step(n) or {}).get("iteration") == plan.iterations for n in FINAL_STEPS)

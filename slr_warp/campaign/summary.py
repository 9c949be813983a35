"""``summary.json`` and ``summary.md``: what a campaign has shown so far, rewritten after every call."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from slr_warp.campaign.state import CampaignState
from slr_warp.runners.checkpoint import checkpoints_by_iteration as checkpoints
from slr_warp.outputs import write_text_atomic

__all__ = ["commit_of_checkout", "summarize", "write_summary"]

TAGS = ("perf/env_steps_per_s", "terrain/mean_level", "episode/length", "episode/reward",
        "episode/end_time_out", "train/diverged_worlds")
RECENT = 10  # iterations averaged for the "so far" figures
VELOCITY_KEYS = ("lvte_norm", "lvte_per_component", "avte", "standing_lvte_norm", "standing_avte", "fall_rate")
"""A command range's numbers in the summary (LVTE both ways, labelled: see slr_warp.evaluation.metrics)."""
LVTE_NOTE = "LVTE norm is the mean of ||e_xy||^2 [m^2/s^2]; LVTE per component, the mean over x and y, is half of it."


def commit_of_checkout() -> str | None:
    """The project's git commit (``-dirty`` with uncommitted changes); ``SLR_WARP_COMMIT`` where
    the checkout is no git repository (a copy of the tree on another machine); else None."""
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode == 0:
            dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, timeout=10).stdout.strip()
            return head.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return os.environ.get("SLR_WARP_COMMIT") or None


def _scalars(train_dir: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    from slr_warp.evaluation.curves import read_run

    try:
        return read_run(train_dir, TAGS).series
    except FileNotFoundError:
        return {}


def _recent(series, tag: str) -> float | None:
    if tag not in series:
        return None
    values = series[tag][1][-RECENT:]
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else None


def summarize(state: CampaignState, card: str, commit: str | None) -> dict[str, Any]:
    """The summary as a JSON-ready dict (see the module docstring of :mod:`slr_warp.campaign`)."""
    from slr_warp.evaluation.metrics import lvte_per_component, rename_legacy_lvte_keys

    plan, run_dir = state.plan, state.run_dir
    series = _scalars(run_dir.train)
    held = checkpoints(run_dir.train)
    iteration = max(held) if held else 0
    rates = series.get("perf/env_steps_per_s", (None, np.array([])))[1]
    rates = rates[1:] if rates.size > 1 else rates  # the run's first iteration includes the warm-up
    velocity: dict[str, Any] = {}
    quick = {it: q for it, q in state.quick_evals.items() if "error" not in q}
    if quick:
        last = quick[max(quick)]
        velocity[f"{plan.quick_eval_range:g}"] = {k: last[k] for k in VELOCITY_KEYS}
        velocity[f"{plan.quick_eval_range:g}"].update(iteration=last["iteration"], source="quick evaluation")
    final = state.step("velocity")
    if final and final["status"] == "done" and (run_dir.results / "velocity.json").is_file():
        report = rename_legacy_lvte_keys(json.loads((run_dir.results / "velocity.json").read_text()))
        for limit in plan.final_eval_ranges:
            metrics = report["results"].get(f"[-{limit:g}, {limit:g}]")
            if metrics:
                norm = metrics["lvte_norm_mean"]  # None where the range had no valid sample
                velocity[f"{limit:g}"] = {
                    "lvte_norm": norm, "lvte_per_component": lvte_per_component(norm),
                    "avte": metrics["avte_mean"], "standing_lvte_norm": metrics.get("standing_lvte_norm"),
                    "standing_avte": metrics.get("standing_avte"), "fall_rate": metrics.get("fall_rate"),
                    "iteration": final["iteration"], "source": "final evaluation",
                }
    for limit in (*plan.final_eval_ranges, plan.quick_eval_range):
        velocity.setdefault(f"{limit:g}", {**dict.fromkeys(VELOCITY_KEYS), "iteration": None, "source": None})
    calls = state.data["calls"]
    length = _recent(series, "episode/length")
    return {
        "plan": plan.name, "description": plan.description, "algo": plan.algo, "seed": plan.seed,
        "num_envs": plan.num_envs, "terrain": plan.terrain, "card": card, "commit": commit,
        "iterations": iteration, "target_iterations": plan.iterations,
        "samples": iteration * plan.num_envs * _steps_per_env(run_dir),
        "calls": len(calls),
        "wall_time_s": round(sum(c.get("wall_s", 0.0) for c in calls), 1),
        "training_time_s": round(sum(c.get("training_s", 0.0) for c in calls), 1),
        "env_steps_per_s": float(np.median(rates)) if rates.size else None,
        "terrain_level": _recent(series, "terrain/mean_level"),
        "episode_length_steps": length,
        "episode_reward": _recent(series, "episode/reward"),
        "time_out_share": _recent(series, "episode/end_time_out"),
        "velocity": velocity,
        "quick_eval": list(quick.values()),
        "steps": {name: record["status"] for name, record in state.data["steps"].items()},
        "train_command": "python train_slr.py " + " ".join(plan.train_command(calls[-1]["device"] if calls else "cuda")),
    }


def _steps_per_env(run_dir) -> int:
    config = run_dir.train / "config.json"
    if config.is_file():
        try:
            return int(json.loads(config.read_text())["algorithm"]["ppo"]["num_steps_per_env"])
        except (ValueError, KeyError, TypeError):
            pass
    return 24


def _cell(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return "-"
    if isinstance(value, float):
        return f"{value:,.0f}" if abs(value) >= 1000 else f"{value:.{digits}f}"
    return str(value)


def markdown(summary: dict[str, Any]) -> str:
    """The summary as a short Markdown report."""
    s = summary
    lines = [
        f"# Campaign `{s['plan']}` (seed {s['seed']})", "", s["description"], "",
        f"- card: {s['card']}; commit: {s['commit'] or 'unknown'}",
        f"- iterations: {s['iterations']} of {s['target_iterations']} ({s['samples']:,} samples, "
        f"{s['num_envs']} envs, terrain {s['terrain']}), {s['calls']} calls, "
        f"{_cell(s['training_time_s'], 0)} s of training in {_cell(s['wall_time_s'], 0)} s",
        f"- end to end: {_cell(s['env_steps_per_s'])} env-steps/s (median over the logged iterations)",
        f"- last {RECENT} iterations: terrain level {_cell(s['terrain_level'], 2)}, episode length "
        f"{_cell(s['episode_length_steps'], 0)} steps, reward {_cell(s['episode_reward'], 2)}, time-outs "
        f"{_cell(s['time_out_share'], 2)} of the episodes that ended",
        f"- training command: `{s['train_command']}`",
        "", "## Velocity tracking on flat ground", "",
        LVTE_NOTE, "",
        "| command range | LVTE norm | LVTE per component | LVTE norm standing still | AVTE | AVTE standing still | "
        "iteration | from |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, v in s["velocity"].items():
        lines.append(f"| [-{key}, {key}] | {_cell(v['lvte_norm'])} | {_cell(v['lvte_per_component'])} | "
                     f"{_cell(v['standing_lvte_norm'])} | {_cell(v['avte'])} | {_cell(v['standing_avte'])} | "
                     f"{_cell(v['iteration'])} | {v['source'] or '-'} |")
    if s["quick_eval"]:
        lines += ["", "## Quick evaluations", "", "| iteration | LVTE norm | LVTE per component | "
                  "LVTE norm standing still | AVTE | AVTE standing still | falls per command |",
                  "|---|---|---|---|---|---|---|"]
        for q in s["quick_eval"]:
            lines.append(f"| {q['iteration']} | {_cell(q['lvte_norm'])} | {_cell(q['lvte_per_component'])} | "
                         f"{_cell(q['standing_lvte_norm'])} | {_cell(q['avte'])} | {_cell(q['standing_avte'])} | "
                         f"{_cell(q['fall_rate'])} |")
    lines += ["", "## Steps", "", *(f"- {name}: {status}" for name, status in s["steps"].items())]
    return "\n".join(lines) + "\n"


def write_summary(state: CampaignState, card: str, commit: str | None) -> dict[str, Any]:
    """Write ``summary.json`` / ``summary.md`` into the folder and into ``results/`` (with a copy
    of the state, the run's config and TensorBoard events), and return the summary."""
    from slr_warp.evaluation.metrics import to_jsonable

    summary = to_jsonable(summarize(state, card, commit))
    run_dir = state.run_dir
    run_dir.results.mkdir(parents=True, exist_ok=True)
    text, report = json.dumps(summary, indent=2) + "\n", markdown(summary)
    for folder in (run_dir.root, run_dir.results):
        write_text_atomic(folder / "summary.json", text)
        write_text_atomic(folder / "summary.md", report)
    shutil.copy2(run_dir.state, run_dir.results / "campaign.json")
    train_copy = run_dir.results / "train"
    train_copy.mkdir(exist_ok=True)
    for path in run_dir.train.glob("events.out.tfevents.*"):
        shutil.copy2(path, train_copy / path.name)
    if (run_dir.train / "config.json").is_file():
        shutil.copy2(run_dir.train / "config.json", train_copy / "config.json")
    return summary

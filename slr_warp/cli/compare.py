"""``slr-compare``: train several methods for several seeds with one budget and compare them.

    slr-compare --algos slr ppo him --seeds 1 2 3 --iterations 1500 --num-envs 4096 --device cuda

Every (method, seed) trains in the same env, rewards, terrain and PPO for the same number of
iterations into ``OUT/<method>_s<seed>/``; then each method's final checkpoints are evaluated for
velocity tracking (LVTE/AVTE on flat ground, ``slr-eval velocity``'s protocol) and one table
(final mean reward, terrain level, LVTE norm, LVTE per component and AVTE per command range, as
mean +- std over seeds) is written as Markdown and JSON, with the training-curve plot.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np


def build_parser() -> argparse.ArgumentParser:
    from slr_warp.runners.config import ALGORITHMS

    p = argparse.ArgumentParser(prog="slr-compare", description=__doc__.split("\n\n")[0], allow_abbrev=False)
    p.add_argument("--algos", nargs="+", default=["slr", "ppo"], choices=sorted(ALGORITHMS))
    p.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3])
    p.add_argument("--iterations", type=int, default=1500, help="training iterations per run")
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--device", default="cuda")
    p.add_argument("--terrain", default="rough")
    p.add_argument("--out", default="runs/compare", help="folder for the runs and the report")
    p.add_argument("--final-window", type=float, default=0.1,
                   help="fraction of the last iterations averaged for the final reward / level")
    p.add_argument("--eval-envs", type=int, default=256, help="envs of the velocity evaluation")
    p.add_argument("--eval-ranges", nargs="+", type=float, default=[1.0, 2.0])
    p.add_argument("--eval-seeds", nargs="+", type=int, default=[1])
    p.add_argument("--hold-s", type=float, default=5.0, help="seconds each evaluation command is held")
    p.add_argument("--settle-s", type=float, default=2.0)
    p.add_argument("--commands-per-env", type=int, default=4)
    p.add_argument("--steps-per-env", type=int, default=None, help="rollout length (default: paper's 24)")
    return p


def final_value(history: list[dict[str, float]], key: str, window: float) -> float | None:
    """Mean of ``key`` over the last ``window`` fraction of the iterations that logged it."""
    values = [h[key] for h in history if key in h and h[key] == h[key]]
    if not values:
        return None
    count = max(1, int(round(len(values) * window)))
    return float(np.mean(values[-count:]))


def mean_std(values: list[float | None]) -> tuple[float | None, float | None]:
    present = [v for v in values if v is not None]
    if not present:
        return None, None
    return float(np.mean(present)), float(np.std(present))


class Stopped(Exception):
    """A stop signal ended the comparison: no table is written."""


def run_config(algo: str, seed: int, args):
    """The training configuration of one (method, seed) run (``build_config``; raises ConfigError)."""
    from slr_warp.runners.config import build_config

    steps = [f"algorithm.ppo.num_steps_per_env={args.steps_per_env}"] if args.steps_per_env is not None else []
    return build_config(algo, num_envs=args.num_envs, seed=seed, terrain=args.terrain, overrides=steps,
                        max_iterations=args.iterations, save_interval=args.iterations)


def train_one(algo: str, seed: int, args, device: str, run_dir: Path, stop=None) -> tuple[Path, list[dict[str, float]]]:
    """Train one (method, seed) run; returns its last checkpoint and the logged scalars.

    ``stop``: the command's :class:`~slr_warp.signals.StopSignal`; a signal during training
    ends the run at its iteration boundary (with a checkpoint) and raises :class:`Stopped`."""
    import torch

    from slr_warp.envs.factory import make_env
    from slr_warp.runners.on_policy_runner import OnPolicyRunner

    from slr_warp.runners.run_folder import RunLock

    cfg = run_config(algo, seed, args)
    torch.manual_seed(seed)
    with RunLock(run_dir, f"the run folder {run_dir}"):  # as train_slr.py holds its --log-dir
        runner = OnPolicyRunner(make_env(cfg, device), cfg, run_dir)
        if stop is None:
            history = runner.learn(args.iterations)
        else:
            with stop.deferred():
                history = runner.learn(args.iterations, stop=stop)
    if stop is not None and stop.signum is not None:
        raise Stopped(f"stopped during {algo} seed {seed} at iteration {runner.iteration} of {args.iterations} "
                      f"(checkpoint in {run_dir}): no comparison written")
    return run_dir / f"model_{runner.iteration}.pt", history


def compare(args, device: str, curves_png: Path, stop=None) -> dict[str, Any]:
    """Train and evaluate every (method, seed); plots the curves to ``curves_png``, returns the report.
    A stop signal during an evaluation raises KeyboardInterrupt at once (nothing is written)."""
    from slr_warp.evaluation.curves import plot_curves, read_run
    from slr_warp.evaluation.velocity import VelocityProtocol, evaluate_velocity

    out = Path(args.out)
    protocol = VelocityProtocol(num_envs=args.eval_envs, ranges=tuple(args.eval_ranges), seeds=tuple(args.eval_seeds),
                                commands_per_env=args.commands_per_env, hold_s=args.hold_s, settle_s=args.settle_s)
    report: dict[str, Any] = {"iterations": args.iterations, "num_envs": args.num_envs, "terrain": args.terrain,
                              "seeds": args.seeds, "methods": {}}
    curves = []
    for algo in args.algos:
        checkpoints, rewards, levels = [], [], []
        for seed in args.seeds:
            run_dir = out / f"{algo}_s{seed}"
            if stop is not None and stop.signum is not None:
                raise Stopped(f"stopped before {algo} seed {seed}: no comparison written")
            print(f"[{algo} seed {seed}] training {args.iterations} iterations into {run_dir}", flush=True)
            checkpoint, history = train_one(algo, seed, args, device, run_dir, stop)
            checkpoints.append(checkpoint)
            rewards.append(final_value(history, "episode/reward", args.final_window))
            levels.append(final_value(history, "terrain/mean_level", args.final_window))
            curves.append(read_run(run_dir, label=algo))
        velocity = evaluate_velocity(checkpoints, protocol, device=device, label=algo)
        entry: dict[str, Any] = {"checkpoints": [str(c) for c in checkpoints]}
        entry["reward_mean"], entry["reward_std"] = mean_std(rewards)
        entry["terrain_level_mean"], entry["terrain_level_std"] = mean_std(levels)
        for name, metrics in velocity["results"].items():
            for key in ("lvte_norm", "lvte_per_component", "avte"):
                entry[f"{key} {name}_mean"] = metrics[f"{key}_mean"]
                entry[f"{key} {name}_std"] = metrics[f"{key}_std"]
        entry["velocity"] = velocity
        report["methods"][algo] = entry
    report["curves"] = plot_curves(curves, curves_png)
    return report


def report_table(report: dict[str, Any]) -> str:
    from slr_warp.evaluation.metrics import markdown_table

    rows = {algo: {k: v for k, v in entry.items() if k not in ("checkpoints", "velocity")}
            for algo, entry in report["methods"].items()}
    paper = "" if report["iterations"] == 6000 else " (the paper trains 6000)"
    title = (f"{report['iterations']} iterations{paper} x {report['num_envs']} envs on {report['terrain']}, "
             f"seeds {report['seeds']} (mean ± std over seeds)")
    return f"{title}\n\n{markdown_table(rows, labels='method')}\n"


def _repeat_problems(args) -> list[str]:
    """A method or seed given twice would train twice into one run folder."""
    problems = []
    for flag, values in (("--algos", args.algos), ("--seeds", args.seeds)):
        repeated = sorted({v for v in values if values.count(v) > 1})
        if repeated:
            problems.append(f"{flag} names {', '.join(map(str, repeated))} more than once: each (method, seed) "
                            "trains into its own folder once")
    return problems


OUTPUTS = ("comparison.json", "comparison.md", "curves.png")
"""The files the comparison writes into ``--out`` (beside the runs' folders)."""


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from slr_warp.signals import run_command

    return run_command(lambda stop: _main(args, stop), "slr-compare")


def _problems(args) -> list[str]:
    """Everything wrong with the command line, before anything is built."""
    from slr_warp.checks import number_problems, output_problems

    problems = number_problems({
        "--iterations": (args.iterations, ">=1"), "--num-envs": (args.num_envs, ">=1"),
        "--eval-envs": (args.eval_envs, ">=1"), "--eval-ranges": (args.eval_ranges, ">0"),
        "--hold-s": (args.hold_s, ">0"), "--settle-s": (args.settle_s, ">=0"),
        "--commands-per-env": (args.commands_per_env, ">=1"), "--steps-per-env": (args.steps_per_env, ">=1"),
        "--final-window": (args.final_window, ">0"),
    })
    if args.settle_s >= args.hold_s:
        problems.append(f"--settle-s ({args.settle_s}) must be shorter than --hold-s ({args.hold_s}): "
                        "nothing would be measured")
    if not problems and args.final_window > 1:
        problems.append(f"--final-window is a fraction of the iterations, in (0, 1], got {args.final_window}")
    problems += _repeat_problems(args)
    if not problems:
        from slr_warp.runners.config import ConfigError

        try:  # every run's configuration, before any of them starts
            for algo in args.algos:
                for seed in args.seeds:
                    run_config(algo, seed, args)
        except ConfigError as exc:
            problems.append(str(exc))
    held = sorted(Path(args.out).glob("*_s*/model_*.pt")) if Path(args.out).is_dir() else []
    if held:
        problems.append(f"--out {args.out} already holds runs ({held[0].relative_to(args.out)}, ...): their "
                        "curves would mix with the new ones; pass another --out")
    if not problems:
        from slr_warp.outputs import overwrite_problems

        problems += overwrite_problems({Path(args.out) / name: "slr-compare" for name in OUTPUTS})
    if not problems:
        problems += output_problems({"--out": args.out}, keep=False)
    return problems


def _main(args, stop) -> int:
    problems = _problems(args)
    device = None
    if not problems:
        from slr_warp.envs.device import DeviceError, resolve_device

        try:
            device = resolve_device(args.device)
        except DeviceError as exc:
            problems.append(str(exc))
    if not problems:  # the largest training run and the evaluation must fit, before either starts
        from slr_warp.runners.memory import memory_problem

        for algo in args.algos:
            cfg = run_config(algo, args.seeds[0], args)
            problem = memory_problem(cfg, device) or memory_problem(cfg, device, args.eval_envs, training=False,
                                                                    flag="--eval-envs")
            if problem:
                problems.append(problem)
                break
    if problems:
        for problem in problems:
            print(f"error: {problem}", file=sys.stderr)
        return 2
    from slr_warp.envs.device import hide_warp_messages
    from slr_warp.envs.factory import TerrainSpecError
    from slr_warp.outputs import Staged, empty_folders_removed
    from slr_warp.runners.run_folder import FolderInUse, RunLock

    hide_warp_messages()
    out = Path(args.out)
    try:  # a comparison stopped or refused before its first run leaves no folder
        with (empty_folders_removed(out), RunLock(out, f"--out {out}"),
              Staged({out / name: "slr-compare" for name in OUTPUTS}) as staged):
            report = compare(args, device, staged.path(out / "curves.png"), stop)
            table = report_table(report)
            staged.path(out / "comparison.json").write_text(json.dumps(report, indent=2, default=str))
            staged.path(out / "comparison.md").write_text(table)
    except (FolderInUse, TerrainSpecError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Stopped as exc:  # at an iteration boundary, with the run's checkpoint
        print(f"slr-compare: {exc}", file=sys.stderr)
        return stop.exit_code or 130
    except OSError as exc:  # a full disk
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())

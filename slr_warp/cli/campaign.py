"""``slr-campaign`` / ``python -m slr_warp.campaign``: a training campaign in budgeted calls.

    slr-campaign runs/paper_s1 --plan paper --budget-s 540 --device cuda
    slr-campaign runs/paper_s1 --budget-s 540            # the next call continues it

Each call runs the next pending steps of the folder's campaign (the throughput benchmark, the
training run with a quick velocity evaluation every few hundred iterations, the final
evaluations at the last iteration) and ends before the budget, at an iteration boundary, so that
the next call on the same machine continues from the folder. ``summary.json`` / ``summary.md``
say after every call what the campaign has shown; ``results/`` holds its small files.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from slr_warp.campaign.plans import PLANS


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="slr-campaign", description=__doc__.split("\n\n")[0], allow_abbrev=False,
                                epilog="Plans: " + "; ".join(f"{n}: {f().description}" for n, f in PLANS.items()))
    p.add_argument("run_dir", metavar="RUN_DIR", help="the campaign's folder (made on the first call)")
    p.add_argument("--budget-s", type=float, required=True, help="seconds this call may take, start-up included")
    p.add_argument("--plan", choices=sorted(PLANS), default=None,
                   help="the plan of a new campaign (default paper); a continued one keeps its own")
    p.add_argument("--device", default="cuda", help="cpu, cuda or cuda:N (default: cuda)")
    p.add_argument("--seed", type=int, default=None, help="a new campaign's training seed (default: the plan's)")
    p.add_argument("--num-envs", type=int, default=None, help="a new campaign's envs (default: the plan's 4096)")
    p.add_argument("--iterations", type=int, default=None,
                   help="the last training iteration (default: the plan's); a later call may raise it")
    p.add_argument("--no-bench", action="store_true",
                   help="a new campaign without the throughput benchmark (e.g. a CPU run, where it says little)")
    p.add_argument("--reserve-s", type=float, default=10.0,
                   help="seconds kept at the end of the budget for the summary (default 10)")
    p.add_argument("--verbose", action="store_true", help="keep Warp's start-up and kernel-loading messages")
    return p


def main(argv: list[str] | None = None) -> int:
    start = time.monotonic()
    args = build_parser().parse_args(argv)
    from slr_warp.signals import run_command

    return run_command(lambda stop: _main(args, start), "slr-campaign")


def _error(text: str) -> int:
    print(f"error: {text}", file=sys.stderr)
    return 2


def _main(args: argparse.Namespace, start: float) -> int:
    from slr_warp.checks import number_problems, unwritable

    problems = number_problems({"--budget-s": (args.budget_s, ">0"), "--seed": (args.seed, ">=0"),
                                "--num-envs": (args.num_envs, ">=1"), "--iterations": (args.iterations, ">=1"),
                                "--reserve-s": (args.reserve_s, ">=0")})
    if not problems and args.reserve_s >= args.budget_s:
        problems.append(f"--reserve-s ({args.reserve_s:g}) must be below --budget-s ({args.budget_s:g})")
    if problems:
        print(f"error: {problems[0]}", file=sys.stderr)
        return 2
    from slr_warp.campaign.plans import plan_problems
    from slr_warp.campaign.state import CampaignState, PlanMismatch, RunDir

    run_dir = RunDir(Path(args.run_dir))
    new = not run_dir.state.is_file()
    if args.no_bench and not new:
        print(f"error: --no-bench only shapes a new campaign; {run_dir.root} already holds one", file=sys.stderr)
        return 2
    asked = _asked_plan(args) if new or args.plan else None
    try:
        state = CampaignState.open(run_dir, asked, extend_to=args.iterations)
    except PlanMismatch as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    problems = [f"{flag} {value} differs from the campaign's {getattr(state.plan, key)}: leave it out to continue "
                "the campaign, or pass another RUN_DIR"
                for flag, key, value in (("--seed", "seed", args.seed), ("--num-envs", "num_envs", args.num_envs))
                if value is not None and value != getattr(state.plan, key)]
    problems += plan_problems(state.plan)
    if problems:
        print(f"error: the plan cannot run: {problems[0]}", file=sys.stderr)
        return 2
    from slr_warp.runners.config import ConfigError

    try:  # the training run's configuration is checked before anything is built
        cfg = state.plan.train_config()
    except ConfigError as exc:
        return _error(f"the plan's training run cannot run: {exc}")
    problem = _newest_checkpoint_problem(run_dir)
    if problem:
        return _error(problem)
    problem = unwritable(run_dir.root, keep=run_dir.root.exists())
    if problem:
        return _error(f"cannot write the campaign to '{run_dir.root}': {problem}")
    from slr_warp.envs.device import start_device

    device, problem = start_device(args.device, args.verbose)
    if problem:
        return _error(problem)
    problem = _memory_problem(state.plan, cfg, device)
    if problem:
        return _error(problem)
    from slr_warp.campaign.run import run_campaign
    from slr_warp.campaign.steps import Budget
    from slr_warp.runners.run_folder import FolderInUse, RunLock

    try:
        with RunLock(run_dir.root, f"the campaign {run_dir.root}"):  # one call at a time
            return run_campaign(state, device, Budget(args.budget_s, reserve=args.reserve_s, start=start))
    except FolderInUse as exc:
        return _error(str(exc))


def _newest_checkpoint_problem(run_dir) -> str | None:
    """Why the training run cannot continue from its newest checkpoint (damaged, non-finite), or None."""
    from slr_warp.runners import checkpoint as ckpt

    held = ckpt.checkpoints_by_iteration(run_dir.train)
    if not held:
        return None
    newest = held[max(held)]
    try:
        ckpt.read(newest)
    except ckpt.CheckpointError as exc:
        before = [path.name for it, path in held.items() if it < max(held)]
        hint = f"the one before is {before[-1]}" if before else "it is the only one"
        return f"the training run cannot continue: {exc}; move {newest.name} out of {run_dir.train} ({hint})"
    return None


def _memory_problem(plan, cfg, device: str) -> str | None:
    """Whether the training run and the largest evaluation fit ``device``, before either starts."""
    from slr_warp.evaluation.terrain_suite import default_suite
    from slr_warp.runners.memory import memory_problem

    tracks = len(plan.terrain_tracks) or len(default_suite())
    evaluations = {"final_eval_envs": plan.final_eval_envs, "quick_eval_envs": plan.quick_eval_envs,
                   "latent_envs": plan.latent_envs, "terrain_trials x tracks": plan.terrain_trials * tracks}
    largest = max(evaluations, key=evaluations.get)
    return (memory_problem(cfg, device) or
            memory_problem(cfg, device, evaluations[largest], training=False, flag=f"the plan's {largest}"))


def _asked_plan(args: argparse.Namespace):
    """``--plan`` (default paper) with the seed, env count and iteration flags."""
    changes = {k: v for k, v in (("seed", args.seed), ("num_envs", args.num_envs), ("iterations", args.iterations))
               if v is not None}
    if args.no_bench:
        changes["bench"] = ()
    return dataclasses.replace(PLANS[args.plan or "paper"](), **changes)


if __name__ == "__main__":
    sys.exit(main())

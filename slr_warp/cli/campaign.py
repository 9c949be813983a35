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
        state.plan.train_config()
    except ConfigError as exc:
        print(f"error: the plan's training run cannot run: {exc}", file=sys.stderr)
        return 2
    problem = unwritable(run_dir.root)
    if problem:
        print(f"error: cannot write the campaign to '{run_dir.root}': {problem}", file=sys.stderr)
        return 2
    from slr_warp.envs.device import start_device

    device, problem = start_device(args.device, args.verbose)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    from slr_warp.campaign.run import run_campaign
    from slr_warp.campaign.steps import Budget

    return run_campaign(state, device, Budget(args.budget_s, reserve=args.reserve_s, start=start))


def _asked_plan(args: argparse.Namespace):
    """``--plan`` (default paper) with the seed, env count and iteration flags."""
    changes = {k: v for k, v in (("seed", args.seed), ("num_envs", args.num_envs), ("iterations", args.iterations))
               if v is not None}
    if args.no_bench:
        changes["bench"] = ()
    return dataclasses.replace(PLANS[args.plan or "paper"](), **changes)


if __name__ == "__main__":
    sys.exit(main())

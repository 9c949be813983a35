"""One call of a campaign: the next pending steps, in order, within a time budget."""

from __future__ import annotations

import sys
import time

from rich.console import Console

from slr_warp.campaign import steps
from slr_warp.campaign.state import CampaignState
from slr_warp.campaign.summary import commit_of_checkout, write_summary

__all__ = ["run_campaign"]


def run_campaign(state: CampaignState, device: str, budget: steps.Budget, console: Console | None = None) -> int:
    """Run what is pending (benchmark, training with quick evaluations, final evaluations) until
    the budget is spent or nothing is left; write the summary. Returns the exit status: 0, 1 when
    a step failed in this call, 130 / 143 after a stop signal."""
    from slr_warp.runners.checkpoint import CheckpointError
    from slr_warp.runners.config import ConfigError
    from slr_warp.runners.run_folder import FolderInUse
    from slr_warp.signals import interrupt_on_stop_signals
    from slr_warp.tools.throughput import device_name

    console = console or Console(soft_wrap=True)
    started = time.monotonic()
    card, commit = device_name(device), commit_of_checkout()
    call = state.begin_call(device=device, card=card, commit=commit, budget_s=budget.seconds)
    failed_before = {n for n, r in state.data["steps"].items() if r["status"] == "failed"}
    outcome = "crashed"  # what the call is recorded as if it ends by an error no step caught
    failure = None
    # a first signal ends the call after the step under way (training: at its iteration boundary,
    # with a checkpoint); a second one at once
    with interrupt_on_stop_signals(defer=True) as stop:
        ctx = steps.StepContext(state, device, budget, console, stop)
        try:
            outcome = _pending(ctx)
        except KeyboardInterrupt:
            outcome = "stopped"
        except (CheckpointError, ConfigError, FolderInUse, OSError) as exc:  # a damaged checkpoint, a full disk
            outcome, failure = f"failed: {exc}", exc
        except Exception as exc:
            outcome = f"crashed: {type(exc).__name__}: {exc}"[:2000]
            raise
        finally:
            call["wall_s"] = round(time.monotonic() - started, 1)
            call["outcome"] = outcome
            state.save()
            summary = write_summary(state, card, commit)
    ctx.say(f"{outcome}; iteration {summary['iterations']} of {summary['target_iterations']}, "
            f"summary in {state.run_dir.root / 'summary.md'} ({call['wall_s']:.0f} s)")
    if failure is not None:
        print(f"error: {failure}", file=sys.stderr)
        return 1
    if stop.exit_code is not None:
        return stop.exit_code
    failed_now = {n for n, r in state.data["steps"].items() if r["status"] == "failed"} - failed_before
    return 1 if failed_now else 0


def _pending(ctx: steps.StepContext) -> str:
    """The call's work; returns how it ended."""
    state, plan, stop = ctx.state, ctx.plan, ctx.stop
    if steps.complete(state):
        return "nothing pending"
    for terrain, captured in plan.bench:
        record = state.step(f"bench_{terrain}")
        if record is not None and record["status"] != "pending":
            continue
        if not steps.bench(ctx, terrain, captured):
            return "budget spent (benchmark waits)"
        if stop.signum is not None:
            return "stopped"
    from slr_warp.runners.non_finite import NonFiniteTraining

    try:
        trained = steps.train(ctx)
    except NonFiniteTraining as exc:  # the weights and checkpoints stay finite; the run cannot go on
        state.record_step("train", "failed", 0.0, error=str(exc))
        ctx.say(f"[red]training stopped: {exc}[/red]")
        return "training failed"
    if trained == "stopped":
        return "stopped"
    if trained == "budget":
        return "budget spent (training continues next call)"
    if not steps.final_steps(ctx):
        return "stopped" if stop.signum is not None else "budget spent (final evaluations continue next call)"
    return "campaign complete"

"""A campaign's folder and the state that carries it from one call to the next.

Layout of ``RUN_DIR``::

    campaign.json        the plan, every step's status and timing, the calls so far (this module)
    summary.json / .md   what the campaign has shown so far (rewritten after every call)
    train/               the training run: config.json, TensorBoard events, model_N.pt
    results/             small files only (JSON, Markdown, PNG, logs, a copy of the TensorBoard
                         events): the folder to copy back from a GPU machine and to commit
    latent/, exported/   the latent analysis' arrays and the exported policy

Every write is atomic, so a call stopped at any point leaves a readable state behind.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

from slr_warp.campaign.plans import Plan, plan_from_dict, plan_problems
from slr_warp.outputs import write_text_atomic

__all__ = ["CampaignState", "PlanMismatch", "RunDir"]

class PlanMismatch(ValueError):
    """A call asks for another plan than the one the folder's campaign runs."""


@dataclasses.dataclass(frozen=True)
class RunDir:
    """The paths of one campaign folder."""

    root: Path

    @property
    def state(self) -> Path:
        return self.root / "campaign.json"

    @property
    def train(self) -> Path:
        return self.root / "train"

    @property
    def results(self) -> Path:
        return self.root / "results"

    @property
    def latent(self) -> Path:
        return self.root / "latent"

    @property
    def exported(self) -> Path:
        return self.root / "exported"


class CampaignState:
    """``campaign.json``: the plan, step records, quick evaluations, timings and calls.

    ``steps[name]`` is ``{"status": "done" | "failed" | "skipped", "seconds", "iteration", ...}``;
    ``quick_eval[str(iteration)]`` the quick evaluation at that iteration; ``durations[kind]`` the
    last measured seconds of a kind of step (what the next call plans with).
    """

    def __init__(self, run_dir: RunDir, data: dict[str, Any]):
        from slr_warp.evaluation.metrics import lvte_per_component, rename_legacy_lvte_keys

        problem = _shape_problem(data)
        if problem:
            raise ValueError(problem)
        self.run_dir = run_dir
        self.data = data
        self.plan = plan_from_dict(data["plan"])
        problems = plan_problems(self.plan)
        if problems:
            raise ValueError(f"the plan: {problems[0]}")
        for key, record in data.get("quick_eval", {}).items():  # a state written before LVTE was labelled
            record = rename_legacy_lvte_keys(record)
            if "lvte_norm" in record and "lvte_per_component" not in record:
                record["lvte_per_component"] = lvte_per_component(record["lvte_norm"])
            data["quick_eval"][key] = record

    @classmethod
    def open(cls, run_dir: RunDir, plan: Plan | None, extend_to: int | None = None) -> CampaignState:
        """The folder's campaign, or a new one for ``plan``.

        A folder that already runs a campaign continues it: ``plan`` must be None or the same plan
        (name, method, seed, envs, terrain, flags), else :class:`PlanMismatch`. ``extend_to`` moves
        the last iteration later (its final evaluations then run again there).
        """
        if run_dir.state.is_file():
            try:
                data = json.loads(run_dir.state.read_text())
                state = cls(run_dir, data)
            except (ValueError, KeyError, TypeError) as exc:
                raise PlanMismatch(f"'{run_dir.state}' is not a readable campaign state ({exc}); "
                                   "pass another RUN_DIR") from exc
            if plan is not None:
                keys = ("name", "algo", "seed", "num_envs", "terrain", "train_options")
                differ = [k for k in keys if getattr(plan, k) != getattr(state.plan, k)]
                if differ:
                    told = ", ".join(f"{k} {getattr(state.plan, k)!r} (asked {getattr(plan, k)!r})" for k in differ)
                    raise PlanMismatch(f"{run_dir.root} holds a campaign with {told}: leave out --plan and the "
                                       "plan's flags to continue it, or pass another RUN_DIR")
        else:
            if plan is None:
                raise PlanMismatch(f"{run_dir.root} holds no campaign yet: pass --plan")
            try:
                state = cls(run_dir, {"plan": dataclasses.asdict(plan), "created": _now(), "steps": {},
                                      "quick_eval": {}, "durations": {}, "calls": []})
            except ValueError as exc:
                raise PlanMismatch(f"{exc}") from None
        if extend_to is not None and extend_to != state.plan.iterations:
            if extend_to < state.plan.iterations:
                raise PlanMismatch(f"--iterations {extend_to} is below the campaign's {state.plan.iterations}: a "
                                   "campaign can only be made longer")
            state.plan = dataclasses.replace(state.plan, iterations=extend_to)
            state.data["plan"] = dataclasses.asdict(state.plan)
        return state

    # ------------------------------------------------------------------ records
    def step(self, name: str) -> dict[str, Any] | None:
        return self.data["steps"].get(name)

    def record_step(self, name: str, status: str, seconds: float, **extra: Any) -> None:
        self.data["steps"][name] = {"status": status, "seconds": round(seconds, 2), "at": _now(), **extra}
        self.save()

    def record_duration(self, kind: str, seconds: float) -> None:
        self.data["durations"][kind] = round(seconds, 3)

    def estimate(self, kind: str) -> float:
        """Seconds a step of ``kind`` is expected to take: its last measured time, else the plan's guess."""
        measured = self.data["durations"].get(kind)
        return float(measured) if measured is not None else float(self.plan.estimates_s.get(kind, 60.0))

    @property
    def quick_evals(self) -> dict[int, dict[str, Any]]:
        return {int(k): v for k, v in sorted(self.data["quick_eval"].items(), key=lambda kv: int(kv[0]))}

    def record_quick_eval(self, iteration: int, result: dict[str, Any]) -> None:
        self.data["quick_eval"][str(iteration)] = result
        self.save()

    def begin_call(self, **info: Any) -> dict[str, Any]:
        call = {"started": _now(), **info}
        self.data["calls"].append(call)
        self.save()
        return call

    def save(self) -> None:
        self.run_dir.root.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.run_dir.state, json.dumps(self.data, indent=2, default=_json_default) + "\n")


_SHAPE = {"plan": dict, "steps": dict, "quick_eval": dict, "durations": dict, "calls": list}
STATUSES = ("done", "failed", "skipped", "pending")


def _shape_problem(data: Any) -> str | None:
    """What in ``campaign.json``'s contents is not the shape this module writes, or None."""
    if not isinstance(data, dict):
        return f"it holds a {type(data).__name__}, not a table of keys"
    for key, kind in _SHAPE.items():
        if not isinstance(data.get(key), kind):
            return f"'{key}' is {type(data.get(key)).__name__ if key in data else 'missing'}, not a {kind.__name__}"
    for name, record in data["steps"].items():
        if not isinstance(record, dict) or record.get("status") not in STATUSES:
            return f"step '{name}' has no status of {', '.join(STATUSES)}"
    if not all(isinstance(v, dict) and str(k).lstrip("-").isdigit() for k, v in data["quick_eval"].items()):
        return "'quick_eval' is not a table of iteration -> result"
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in data["durations"].values()):
        return "'durations' is not a table of seconds"
    if not all(isinstance(call, dict) for call in data["calls"]):
        return "'calls' is not a list of tables"
    return None


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _json_default(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")

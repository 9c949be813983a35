"""Campaign plans: what one training campaign runs, as a plain dataclass per named plan.

A plan fixes the training run (its ``train_slr.py`` flags, env count, seed, length), how often it
is evaluated on the way, the throughput benchmark done first and the final evaluations. It is
saved in the campaign's folder on its first call; later calls continue that plan.
"""

from __future__ import annotations

import dataclasses
import inspect
import typing
from dataclasses import dataclass
from typing import Any

from slr_warp.config_fields import checked, config_problems, one_of, ranged, text
from slr_warp.runners.config import ALGORITHMS, TrainConfig, build_config
from slr_warp.tools.bench import CAPTURED

__all__ = ["PLANS", "Plan", "plan_from_dict", "plan_problems"]

TRAIN_OPTIONS = tuple(name for name in inspect.signature(build_config).parameters
                      if name not in ("algo", "num_envs", "seed", "terrain", "max_iterations", "save_interval"))
"""The keyword arguments of :func:`~slr_warp.runners.config.build_config` a plan may set (the
others are the plan's own fields)."""


def _options_problem(options: dict) -> str | None:
    unknown = sorted(set(options) - set(TRAIN_OPTIONS))
    return f"unknown options {', '.join(unknown)} (known: {', '.join(TRAIN_OPTIONS)})" if unknown else None


def _bench_problem(pairs: tuple) -> str | None:
    bad = [pair for pair in pairs if pair[1] not in CAPTURED]
    return f"{bad[0]}: the second of each pair is one of {', '.join(CAPTURED)}" if bad else None


def _tracks_problem(tracks: tuple) -> str | None:
    from slr_warp.evaluation.terrain_suite import track_problems

    return next(iter(track_problems(tracks)), None)


def _estimates_problem(estimates: dict) -> str | None:
    bad = {k: v for k, v in estimates.items() if not v >= 0}
    return f"seconds must be >= 0, got {bad}" if bad else None


@dataclass(frozen=True)
class Plan:
    """One campaign.

    Attributes:
        name: the plan's name (``--plan``).
        description: one line for the summary.
        train_options: the training run's settings besides those the fields below set: keyword
            arguments of :func:`~slr_warp.runners.config.build_config` (``train_slr.py``'s flags
            by name: ``control``, ``randomization``, ``overrides`` as ``--set`` items, ...).
        algo, seed, num_envs, terrain: the training run's method, seed, parallel worlds and terrain.
        iterations: the last training iteration; the final evaluations run there.
        save_interval: iterations between checkpoints (a machine taken back loses at most these).
        quick_eval_interval: iterations between quick velocity evaluations (a multiple of
            ``save_interval``: each reads that iteration's checkpoint).
        quick_eval_envs, quick_eval_range, quick_eval_commands, quick_eval_hold_s, quick_eval_settle_s:
            the quick evaluation: envs, command half-width [m/s, rad/s], commands per env, and the
            seconds each is held / not measured after a change.
        bench: (terrain, captured) pairs: one ``slr_warp.tools.bench --profile`` run each, with
            ``--captured`` as given (a failed graph capture can break the other graph of a process).
        bench_envs, bench_steps, bench_iterations: the benchmark's env count, env steps per timing
            and training iterations timed.
        final_eval_envs, final_eval_ranges, final_eval_seeds, final_eval_commands, final_eval_hold_s,
            final_eval_settle_s: ``slr-eval velocity`` at the last iteration (paper Table 1 ranges).
        terrain_trials, terrain_time_limit_s, terrain_tracks: ``slr-eval terrain`` (tracks as
            ``--track`` texts; empty: the full suite).
        latent_envs, latent_time_limit_s, latent_max_points, latent_perplexity: ``slr-eval latent``
            (time limit None: the course length / speed + 10 s).
        estimates_s: seconds each step is expected to take before it has been timed once (name ->
            seconds; a step that does not fit the budget left waits for the next call).
    """

    name: str = text()
    description: str = text()
    train_options: dict[str, Any] = checked(None, _options_problem, factory=dict)
    algo: str = one_of("slr", ALGORITHMS)
    seed: int = ranged(1, "[0, 2147483647]")
    num_envs: int = ranged(4096, ">= 1")
    terrain: str = text("rough")
    iterations: int = ranged(6000, ">= 1")
    save_interval: int = ranged(50, ">= 1")
    quick_eval_interval: int = ranged(250, ">= 1")
    quick_eval_envs: int = ranged(64, ">= 1")
    quick_eval_range: float = ranged(1.0, "> 0")
    quick_eval_commands: int = ranged(4, ">= 1")
    quick_eval_hold_s: float = ranged(5.0, "> 0")
    quick_eval_settle_s: float = ranged(2.0, ">= 0")
    bench: tuple[tuple[str, str], ...] = checked((("rough", "update"), ("plane", "policy")), _bench_problem)
    bench_envs: int = ranged(4096, ">= 1")
    bench_steps: int = ranged(40, ">= 1")
    bench_iterations: int = ranged(2, ">= 1")
    final_eval_envs: int = ranged(256, ">= 1")
    final_eval_ranges: tuple[float, ...] = ranged((1.0, 2.0), "> 0", nonempty=True)
    final_eval_seeds: tuple[int, ...] = ranged((1, 2, 3), ">= 0", nonempty=True)
    final_eval_commands: int = ranged(4, ">= 1")
    final_eval_hold_s: float = ranged(5.0, "> 0")
    final_eval_settle_s: float = ranged(2.0, ">= 0")
    terrain_trials: int = ranged(8, ">= 1")
    terrain_time_limit_s: float = ranged(20.0, "> 0")
    terrain_tracks: tuple[str, ...] = checked((), _tracks_problem)
    latent_envs: int = ranged(4, ">= 1")
    latent_time_limit_s: float | None = ranged(None, "> 0")
    latent_max_points: int = ranged(5000, ">= 1")
    latent_perplexity: float = ranged(30.0, "> 0")
    estimates_s: dict[str, float] = checked(None, _estimates_problem, factory=lambda: {
        "bench": 150.0, "quick_eval": 40.0, "velocity": 120.0, "terrain": 240.0, "latent": 120.0,
        "curves": 15.0, "export": 20.0,
    })

    def relation_problems(self, prefix: str = "") -> list[str]:
        problems = []
        if self.quick_eval_interval % self.save_interval:
            problems.append(f"quick_eval_interval ({self.quick_eval_interval}) must be a multiple of save_interval "
                            f"({self.save_interval}): each quick evaluation reads that iteration's checkpoint")
        for kind in ("quick_eval", "final_eval"):
            hold, settle = getattr(self, f"{kind}_hold_s"), getattr(self, f"{kind}_settle_s")
            if not settle < hold:
                problems.append(f"{kind}: need 0 <= settle ({settle} s) < hold ({hold} s)")
        return problems

    def train_config(self) -> TrainConfig:
        """The training run's configuration (raises ``ConfigError`` when it cannot run)."""
        return build_config(self.algo, num_envs=self.num_envs, seed=self.seed, terrain=self.terrain,
                            max_iterations=self.iterations, save_interval=self.save_interval, **self.train_options)

    def train_command(self, device: str = "cuda") -> list[str]:
        """The ``train_slr.py`` arguments of the same run, as a user would type them (shown in the summary)."""
        flags = []
        for name, value in self.train_options.items():
            flag = "--set" if name == "overrides" else "--" + name.replace("_", "-")
            if isinstance(value, bool):
                flags += [flag] if value else []
            else:
                flags += [flag, *map(str, value)] if isinstance(value, (list, tuple)) else [flag, str(value)]
        return [*flags, "--algo", self.algo, "--num-envs", str(self.num_envs), "--seed", str(self.seed),
                "--terrain", self.terrain, "--max-iterations", str(self.iterations),
                "--save-interval", str(self.save_interval), "--device", device]


def paper() -> Plan:
    """SLR with the paper's settings (table A2 randomisation, Kp 20 / Kd 0.5), 4096 envs, rough terrain."""
    return Plan("paper", "SLR, the paper's settings (randomisation table A2, Kp 20, Kd 0.5), rough terrain")


def released() -> Plan:
    """SLR with the released code's control and milder randomisation, otherwise as ``paper``."""
    return Plan("released", "SLR, the released code's control (Kp 40, Kd 1.0, hip x0.5, action filter) and "
                "randomisation, rough terrain", train_options={"control": "released", "randomization": "released"})


def smoke() -> Plan:
    """Every step at toy sizes on a plane: checks the whole campaign on a CPU in minutes."""
    return Plan(
        "smoke", "every step of a campaign at toy sizes (a pipeline check, not a result)",
        train_options={"overrides": ("algorithm.ppo.num_steps_per_env=8",)}, num_envs=4, terrain="plane", iterations=4,
        save_interval=1, quick_eval_interval=2, quick_eval_envs=2, quick_eval_commands=1, quick_eval_hold_s=0.4,
        quick_eval_settle_s=0.1, bench=(("plane", "none"),), bench_envs=2, bench_steps=4, bench_iterations=1,
        final_eval_envs=2, final_eval_ranges=(1.0, 2.0), final_eval_seeds=(1,), final_eval_commands=1,
        final_eval_hold_s=0.4, final_eval_settle_s=0.1, terrain_trials=1, terrain_time_limit_s=0.4,
        terrain_tracks=("flat",), latent_envs=1, latent_time_limit_s=0.6, latent_max_points=30,
        latent_perplexity=5.0,
        estimates_s={"bench": 5.0, "quick_eval": 2.0, "velocity": 2.0, "terrain": 2.0, "latent": 2.0,
                     "curves": 1.0, "export": 1.0},
    )


PLANS = {"paper": paper, "released": released, "smoke": smoke}
"""Plan names accepted by ``--plan`` and the functions building them."""


def plan_from_dict(data: dict) -> Plan:
    """Inverse of ``dataclasses.asdict`` for a Plan read back from JSON (lists become tuples); the
    values are checked by :func:`plan_problems`. A plan saved with ``train_args`` (the training
    run's flags, as older versions kept them) gets the same ``train_options``."""
    if not isinstance(data, dict):
        raise ValueError(f"the plan is a {type(data).__name__}, not a table of keys")
    values = dict(data)
    if "train_args" in values:
        values["train_options"] = _options_of_flags(values.pop("train_args"))
    names = {f.name for f in dataclasses.fields(Plan)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"unknown plan fields {', '.join(unknown)}")
    hints = typing.get_type_hints(Plan)
    for key, value in values.items():
        if typing.get_origin(hints[key]) is tuple and isinstance(value, list):
            values[key] = tuple(tuple(v) if isinstance(v, list) else v for v in value)
    if isinstance(values.get("train_options"), dict):
        values["train_options"] = {k: tuple(v) if isinstance(v, list) else v
                                   for k, v in values["train_options"].items()}
    return Plan(**values)


def _options_of_flags(flags: list[str]) -> dict[str, Any]:
    """``train_slr.py`` flags as saved by older campaigns -> build_config keyword arguments."""
    options: dict[str, Any] = {}
    i = 0
    while i < len(flags):
        name, i = str(flags[i]).removeprefix("--").replace("-", "_"), i + 1
        values = []
        while i < len(flags) and not str(flags[i]).startswith("--"):
            values.append(flags[i])
            i += 1
        if name in ("set", "non_colliding"):
            options["overrides" if name == "set" else name] = tuple(values)
        elif name in ("kp", "kd"):
            options[name] = float(values[0])
        else:
            options[name] = values[0] if values else True
    return options


def plan_problems(plan: Plan) -> list[str]:
    """What makes ``plan`` unrunnable, one line each (empty: it can run): each field's declared
    range (:mod:`slr_warp.config_fields`) and the relations between them."""
    return config_problems(plan)

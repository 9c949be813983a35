"""Campaign plans: what one training campaign runs, as a plain dataclass per named plan.

A plan fixes the training run (its ``train_slr.py`` flags, env count, seed, length), how often it
is evaluated on the way, the throughput benchmark done first and the final evaluations. It is
saved in the campaign's folder on its first call; later calls continue that plan.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

__all__ = ["PLANS", "Plan", "plan_from_dict", "plan_problems"]


@dataclass(frozen=True)
class Plan:
    """One campaign.

    Attributes:
        name: the plan's name (``--plan``).
        description: one line for the summary.
        train_args: ``train_slr.py`` flags of the training run, besides those the fields below set.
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

    name: str
    description: str
    train_args: tuple[str, ...] = ()
    algo: str = "slr"
    seed: int = 1
    num_envs: int = 4096
    terrain: str = "rough"
    iterations: int = 6000
    save_interval: int = 50
    quick_eval_interval: int = 250
    quick_eval_envs: int = 64
    quick_eval_range: float = 1.0
    quick_eval_commands: int = 4
    quick_eval_hold_s: float = 5.0
    quick_eval_settle_s: float = 2.0
    bench: tuple[tuple[str, str], ...] = (("rough", "update"), ("plane", "policy"))
    bench_envs: int = 4096
    bench_steps: int = 40
    bench_iterations: int = 2
    final_eval_envs: int = 256
    final_eval_ranges: tuple[float, ...] = (1.0, 2.0)
    final_eval_seeds: tuple[int, ...] = (1, 2, 3)
    final_eval_commands: int = 4
    final_eval_hold_s: float = 5.0
    final_eval_settle_s: float = 2.0
    terrain_trials: int = 8
    terrain_time_limit_s: float = 20.0
    terrain_tracks: tuple[str, ...] = ()
    latent_envs: int = 4
    latent_time_limit_s: float | None = None
    latent_max_points: int = 5000
    latent_perplexity: float = 30.0
    estimates_s: dict[str, float] = field(default_factory=lambda: {
        "bench": 150.0, "quick_eval": 40.0, "velocity": 120.0, "terrain": 240.0, "latent": 120.0,
        "curves": 15.0, "export": 20.0,
    })

    def train_command(self, device: str = "cuda") -> list[str]:
        """The ``train_slr.py`` arguments of the training run (what a user would type)."""
        return [*self.train_args, "--algo", self.algo, "--num-envs", str(self.num_envs), "--seed", str(self.seed),
                "--terrain", self.terrain, "--max-iterations", str(self.iterations),
                "--save-interval", str(self.save_interval), "--device", device]


def paper() -> Plan:
    """SLR with the paper's settings (table A2 randomisation, Kp 20 / Kd 0.5), 4096 envs, rough terrain."""
    return Plan("paper", "SLR, the paper's settings (randomisation table A2, Kp 20, Kd 0.5), rough terrain")


def released() -> Plan:
    """SLR with the released code's control and milder randomisation, otherwise as ``paper``."""
    return Plan("released", "SLR, the released code's control (Kp 40, Kd 1.0, hip x0.5, action filter) and "
                "randomisation, rough terrain", train_args=("--control", "released", "--randomization", "released"))


def smoke() -> Plan:
    """Every step at toy sizes on a plane: checks the whole campaign on a CPU in minutes."""
    return Plan(
        "smoke", "every step of a campaign at toy sizes (a pipeline check, not a result)",
        train_args=("--set", "algorithm.ppo.num_steps_per_env=8"), num_envs=4, terrain="plane", iterations=4,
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
    """Inverse of ``dataclasses.asdict`` for a Plan read back from JSON (lists become tuples)."""
    names = {f.name for f in dataclasses.fields(Plan)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"unknown plan fields {', '.join(unknown)}")
    values = dict(data)
    for key in ("train_args", "final_eval_ranges", "final_eval_seeds", "terrain_tracks"):
        if key in values:
            values[key] = tuple(values[key])
    if "bench" in values:
        values["bench"] = tuple(tuple(pair) for pair in values["bench"])
    return Plan(**values)


def plan_problems(plan: Plan) -> list[str]:
    """What makes ``plan`` unrunnable, one line each (empty: it can run)."""
    problems = []
    for name in ("num_envs", "iterations", "save_interval", "quick_eval_interval", "quick_eval_envs",
                 "quick_eval_commands", "bench_envs", "bench_steps", "bench_iterations", "final_eval_envs",
                 "final_eval_commands", "terrain_trials", "latent_envs", "latent_max_points"):
        if getattr(plan, name) < 1:
            problems.append(f"{name} must be >= 1, got {getattr(plan, name)}")
    if plan.quick_eval_interval % plan.save_interval:
        problems.append(f"quick_eval_interval ({plan.quick_eval_interval}) must be a multiple of save_interval "
                        f"({plan.save_interval}): each quick evaluation reads that iteration's checkpoint")
    for prefix in ("quick_eval", "final_eval"):
        hold, settle = getattr(plan, f"{prefix}_hold_s"), getattr(plan, f"{prefix}_settle_s")
        if not 0.0 <= settle < hold:
            problems.append(f"{prefix}: need 0 <= settle ({settle} s) < hold ({hold} s)")
    if not plan.final_eval_ranges or not plan.final_eval_seeds:
        problems.append("final_eval_ranges and final_eval_seeds need at least one value each")
    return problems

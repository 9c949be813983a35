"""Velocity tracking on flat ground (the SLR paper's Table 1): LVTE and AVTE.

Protocol (see ``docs/evaluation.md``): ``num_envs`` robots on a ground plane, evaluation env
config (no noise, randomisation or pushes). Each env gets ``commands_per_env`` commands in a
row, each held for ``hold_s`` seconds; (vx, vy, yaw rate) are drawn independently and uniformly
in [-r, r] (m/s, m/s, rad/s) for each range r. Samples in the first ``settle_s`` seconds after
each command change do not count; a fall excludes the env until the next command (the env is
reset and given the same command again, and the settle time covers its start-up). Each
evaluation seed draws other commands; several checkpoints (e.g. training seeds) pool as seeds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from slr_warp.evaluation.loading import EvaluationError, LoadedActor, load_actor
from slr_warp.evaluation.metrics import TrackingErrorAccumulator, TrackingErrors, aggregate_seeds, markdown_table
from slr_warp.evaluation.progress import progress
from slr_warp.evaluation.reporting import range_label, rename_columns
from slr_warp.evaluation.rollout import duration_steps, evaluation_config, scripted_commands_config, set_commands

__all__ = ["TABLE_TITLE", "VelocityProtocol", "evaluate_velocity", "sample_commands", "track_velocity",
           "velocity_table"]

TABLE_TITLE = ("Velocity tracking (LVTE norm = mean ||e_xy||^2, LVTE per component = half of it, m^2/s^2; "
               "AVTE rad^2/s^2)")
"""The heading of ``velocity.md``."""


@dataclass(frozen=True)
class VelocityProtocol:
    """Settings of the velocity-tracking evaluation.

    Attributes:
        num_envs: robots evaluated in parallel per run.
        ranges: half-widths r of the command ranges [-r, r] (m/s for vx, vy; rad/s for yaw rate).
        seeds: evaluation seeds; each draws its own commands.
        commands_per_env: commands each env follows in a row.
        hold_s: how long each command is held [s].
        settle_s: time after each command change that is not measured [s].
    """

    num_envs: int = 256
    ranges: tuple[float, ...] = (1.0, 2.0)
    seeds: tuple[int, ...] = (1, 2, 3)
    commands_per_env: int = 4
    hold_s: float = 5.0
    settle_s: float = 2.0

    def __post_init__(self) -> None:
        if self.num_envs < 1 or self.commands_per_env < 1:
            raise ValueError("num_envs and commands_per_env must be >= 1")
        if not self.ranges or any(not r > 0.0 for r in self.ranges):
            raise ValueError(f"command ranges must be positive half-widths, got {self.ranges}")
        if not self.seeds:
            raise ValueError("give at least one evaluation seed")
        if not (0.0 <= self.settle_s < self.hold_s):
            raise ValueError(f"need 0 <= settle_s < hold_s, got settle {self.settle_s} s, hold {self.hold_s} s")

    @property
    def duration_s(self) -> float:
        """Length of one run [s]."""
        return self.commands_per_env * self.hold_s


def sample_commands(env_count: int, command_count: int, limit: float, seed: int) -> Tensor:
    """(command_count, env_count, 3) float32 commands uniform in [-limit, limit], reproducible
    from (seed, limit)."""
    generator = torch.Generator().manual_seed(int(seed) * 1_000_003 + int(round(limit * 1000)))
    return (torch.rand(command_count, env_count, 3, generator=generator) * 2.0 - 1.0) * float(limit)


def track_velocity(env, actor: LoadedActor, commands: Tensor, hold_steps: int, settle_steps: int,
                   standing: TrackingErrorAccumulator | None = None) -> tuple[TrackingErrors, Tensor]:
    """Run the commands (K, N, 3) on ``env`` (K windows of ``hold_steps`` policy steps each).

    Returns (tracking errors over the valid samples, falls per env (N,) int64). ``standing``, if
    given, is fed the same commands and valid samples with a zero velocity: the errors of a robot
    that stands still, the reference a policy must beat to count as tracking.
    """
    device = env.obs_t.device
    n = env.num_envs
    accumulator = TrackingErrorAccumulator(n, device)
    falls = torch.zeros(n, dtype=torch.int64, device=device)
    env.reset()
    with torch.inference_mode(), progress("velocity tracking", len(commands) * hold_steps) as advance:
        for k, window in enumerate(commands):
            command = window.to(device)
            set_commands(env, command)
            alive = torch.ones(n, dtype=torch.bool, device=device)
            for step in range(hold_steps):
                _, _, done, info = env.step(actor.act(env.obs_t, env.history_t))
                ended = done.bool()
                alive &= ~ended
                lin, ang = env.base_lin_vel_t, env.base_ang_vel_t
                velocity = torch.stack((lin[:, 0], lin[:, 1], ang[:, 2]), -1)
                valid = alive if step >= settle_steps else torch.zeros_like(alive)
                accumulator.update(command, velocity, valid)
                if standing is not None:
                    standing.update(command, torch.zeros_like(velocity), valid)
                if bool(ended.any()):
                    falls += info["terminated"].long()
                    set_commands(env, command, ended)
                advance(1)
    return accumulator.result(), falls


def evaluate_velocity(paths: Sequence[str | Path], protocol: VelocityProtocol, device: str = "cpu",
                      label: str | None = None) -> dict[str, Any]:
    """Evaluate checkpoints (or exported TorchScript policies) with ``protocol``.

    Every (checkpoint, seed) pair is one run; per range the result holds ``aggregate_seeds`` over
    the runs (mean and std of the headline LVTE norm, LVTE per component and AVTE), the mean and
    std over all envs of all runs of the per-env values (``lvte_norm_env_mean`` ...), the fall
    rate (falls per env and command), the errors of standing still on the same samples
    (``standing_lvte_norm``, ``standing_avte``, means over the runs) and each run's numbers under
    ``runs``.
    """
    from slr_warp.envs.go2_env import Go2Env

    if not paths:
        raise EvaluationError("give at least one checkpoint")
    runs: dict[float, list[dict[str, Any]]] = {r: [] for r in protocol.ranges}
    errors: dict[float, list[TrackingErrors]] = {r: [] for r in protocol.ranges}
    methods = []
    for path in paths:
        actor = load_actor(path, device)
        methods.append(actor.method)
        cfg = evaluation_config(actor.env_cfg, protocol.num_envs, seed=protocol.seeds[0],
                                duration_s=protocol.duration_s)
        cfg = scripted_commands_config(cfg)
        env = Go2Env(cfg, device=device, terrain=None)
        hold = duration_steps(protocol.hold_s, cfg.policy_dt)
        settle = duration_steps(protocol.settle_s, cfg.policy_dt) if protocol.settle_s > 0 else 0
        for limit in protocol.ranges:
            for seed in protocol.seeds:
                commands = sample_commands(protocol.num_envs, protocol.commands_per_env, limit, seed)
                standing = TrackingErrorAccumulator(protocol.num_envs, env.obs_t.device)
                result, falls = track_velocity(env, actor, commands, hold, settle, standing)
                still = standing.result()
                errors[limit].append(result)
                runs[limit].append({
                    "checkpoint": str(path), "seed": seed, **result.to_dict(),
                    "falls": int(falls.sum()), "standing_lvte_norm": still.lvte_norm, "standing_avte": still.avte,
                })
    results = {}
    for limit in protocol.ranges:
        results[range_label(limit)] = _summary(errors[limit], runs[limit], protocol)
    method = methods[0] if len(set(methods)) == 1 else "+".join(sorted(set(methods)))
    return {
        "label": label or method,
        "method": method,
        "checkpoints": [str(p) for p in paths],
        "protocol": {**dataclasses.asdict(protocol), "duration_s": protocol.duration_s,
                     "policy_dt_s": cfg.policy_dt, "terrain": "plane",
                     "measured": "base-frame vx, vy (m/s) and yaw rate (rad/s)"},
        "results": results,
    }


def _summary(errors: list[TrackingErrors], runs: list[dict[str, Any]], protocol: VelocityProtocol) -> dict[str, Any]:
    out = aggregate_seeds(errors)
    for key in ("lvte_norm", "avte"):
        per_env = np.concatenate([getattr(e, f"{key}_per_env") for e in errors])
        per_env = per_env[~np.isnan(per_env)]
        out[f"{key}_env_mean"] = float(per_env.mean()) if per_env.size else None
        out[f"{key}_env_std"] = float(per_env.std()) if per_env.size else None
    windows = len(runs) * protocol.num_envs * protocol.commands_per_env
    out["fall_rate"] = sum(r["falls"] for r in runs) / windows
    for key in ("standing_lvte_norm", "standing_avte"):
        values = [r[key] for r in runs]
        out[key] = float(np.mean(values))  # NaN where a run had no valid sample, as the headline
    out["valid_samples"] = sum(r["valid_samples"] for r in runs)
    out["runs"] = runs
    return out


def velocity_table(report: dict[str, Any]) -> str:
    """Markdown table: one row per (label, range); LVTE norm, LVTE per component and AVTE as
    mean ± std over seeds, the per-env spread, standing still's errors and the fall rate."""
    rows = {(report["label"], name): metrics for name, metrics in report["results"].items()}
    columns = ["lvte_norm", "lvte_per_component", "avte", "lvte_norm_env", "avte_env", "standing_lvte_norm",
               "standing_avte", "fall_rate", "seed_count"]
    table = markdown_table(rows, columns=columns, labels=("method", "command range"))
    return rename_columns(table, {"lvte_norm_env": "LVTE norm over envs", "avte_env": "AVTE over envs",
                                  "standing_lvte_norm": "LVTE norm standing still",
                                  "standing_avte": "AVTE standing still", "fall_rate": "falls per command",
                                  "seed_count": "runs"})

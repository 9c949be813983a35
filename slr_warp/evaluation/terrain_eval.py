"""Terrain tests (a simulated counterpart of the paper's real-robot Table 2).

``trials`` robots per track walk +x at ``speed`` with heading 0 (the env's heading controller
steers), evaluation env config (no noise, randomisation or pushes) with a small random spawn
offset ``spawn_offset`` so that trials differ. See :mod:`slr_warp.evaluation.terrain_metrics`
for the outcome rules and :mod:`slr_warp.evaluation.terrain_suite` for the tracks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch

from slr_warp.evaluation.loading import LoadedActor, load_actor
from slr_warp.evaluation.metrics import markdown_table
from slr_warp.evaluation.progress import progress
from slr_warp.evaluation.reporting import rename_columns
from slr_warp.evaluation.rollout import duration_steps, evaluation_config, straight_walk_config
from slr_warp.evaluation.terrain_metrics import TrialTracker, highest_step, summarize_trials
from slr_warp.evaluation.terrain_suite import TRACK_KINDS, TestTerrain, TrackSpec, build_test_terrain, default_suite

__all__ = ["TerrainProtocol", "evaluate_terrain", "run_trials", "terrain_table"]


@dataclass(frozen=True)
class TerrainProtocol:
    """Settings of the terrain tests.

    Attributes:
        trials: robots per track.
        speed: commanded forward speed [m/s].
        time_limit_s: time allowed per trial [s].
        spawn_offset: uniform spawn offset in x and y [m].
        horizontal_scale: height-sample spacing of the test grid [m].
        track_width: width of each track [m].
        success_threshold: success rate a step height needs to count as climbed.
        seed: env seed (spawn offsets) and seed of the rough ground.
    """

    trials: int = 8
    speed: float = 0.5
    time_limit_s: float = 20.0
    spawn_offset: float = 0.2
    horizontal_scale: float = 0.058
    track_width: float = 2.0
    success_threshold: float = 0.5
    seed: int = 1

    def __post_init__(self) -> None:
        if self.trials < 1 or not self.time_limit_s > 0.0 or not self.speed > 0.0:
            raise ValueError("need trials >= 1, time_limit_s > 0 and speed > 0")
        if not 0.0 <= self.spawn_offset < 0.5 * self.track_width:
            raise ValueError(f"spawn_offset must lie in [0, track_width / 2), got {self.spawn_offset}")


def run_trials(actor: LoadedActor, suite: TestTerrain, protocol: TerrainProtocol,
               device: str = "cpu") -> list[dict[str, Any]]:
    """Roll out ``protocol.trials`` envs per track of ``suite``; one outcome dict per track."""
    from slr_warp.envs.go2_env import Go2Env
    from slr_warp.evaluation.track_ground import TrackGround

    tracks = suite.tracks
    n = len(tracks) * protocol.trials
    cfg = evaluation_config(actor.env_cfg, n, seed=protocol.seed, duration_s=protocol.time_limit_s,
                            xy_offset=protocol.spawn_offset)
    cfg = straight_walk_config(cfg, protocol.speed)
    env = Go2Env(cfg, device=device, terrain=TrackGround(suite))
    # envs fill the tracks (columns) in consecutive blocks of `trials`
    track_of_env = [i * len(tracks) // n for i in range(n)]
    geometry = torch.tensor([[tracks[k].spawn_x, tracks[k].x_target, tracks[k].y_center] for k in track_of_env],
                            dtype=torch.float64, device=env.obs_t.device)
    tracker = TrialTracker(geometry[:, 0], geometry[:, 1], geometry[:, 2], 0.5 * suite.track_width)
    env.reset()
    base_pos = _base_position_view(env)
    steps = duration_steps(protocol.time_limit_s, cfg.policy_dt)
    with torch.inference_mode(), progress(f"terrain tests ({len(tracks)} tracks x {protocol.trials})", steps) as advance:
        for step in range(steps):
            _, _, done, _ = env.step(actor.act(env.obs_t, env.history_t))
            # done = fall or diverged (no time-out: the episode outlasts the time limit)
            tracker.update(base_pos, done, (step + 1) * cfg.policy_dt)
            advance(1)
            if not bool(tracker.active.any()):
                break
    outcomes = tracker.outcomes()
    results = []
    for k, track in enumerate(tracks):
        rows = [i for i, t in enumerate(track_of_env) if t == k]
        per_track = {key: value[rows] for key, value in outcomes.items()}
        summary = summarize_trials(per_track, track.edges)
        results.append({"track": track.label, "kind": track.spec.kind, "spec": asdict(track.spec),
                        "x_target_m": track.x_target - track.spawn_x, **summary})
    return results


def _base_position_view(env) -> torch.Tensor:
    """(N, 3) torch view [m] of the env's base positions (refreshed by every step)."""
    import warp as wp

    return wp.to_torch(env.base_pos)


def evaluate_terrain(path: str | Path, protocol: TerrainProtocol, specs: Sequence[TrackSpec] | None = None,
                     device: str = "cpu", label: str | None = None) -> dict[str, Any]:
    """Run the terrain tests for one checkpoint (or exported TorchScript policy).

    Returns ``{"label", "method", "checkpoint", "protocol", "tracks": [per-track results],
    "summary": {"max_step_height_m", "max_step_height_any_m", "stairs_up_success_rate", ...}}``.
    """
    actor = load_actor(path, device)
    specs = list(specs) if specs is not None else default_suite()
    suite = build_test_terrain(specs, horizontal_scale=protocol.horizontal_scale,
                               track_width=protocol.track_width, seed=protocol.seed)
    tracks = run_trials(actor, suite, protocol, device)
    steps = [t for t in tracks if t["kind"] == "step"]
    heights = [t["spec"]["height"] for t in steps]
    rates = [t["success_rate"] for t in steps]
    summary: dict[str, Any] = {
        "max_step_height_m": highest_step(heights, rates, protocol.success_threshold),
        "max_step_height_any_m": highest_step(heights, rates, 1e-9),
        "mean_success_rate": sum(t["success_rate"] for t in tracks) / len(tracks),
    }
    for kind in (k for k in TRACK_KINDS if k not in ("flat", "step")):
        chosen = [t for t in tracks if t["kind"] == kind]
        if chosen:
            summary[f"{kind}_success_rate"] = sum(t["success_rate"] for t in chosen) / len(chosen)
    return {
        "label": label or actor.method,
        "method": actor.method,
        "checkpoint": str(path),
        "protocol": asdict(protocol),
        "tracks": tracks,
        "summary": summary,
    }


def terrain_table(report: dict[str, Any]) -> str:
    """Markdown table: one row per track (success, progress, stairs/edges climbed, falls), then
    the step-height summary."""
    rows = {(report["label"], t["track"]): t for t in report["tracks"]}
    columns = ["success_rate", "progress", "edges_climbed", "edge_count", "fall_rate", "off_track_rate",
               "time_to_target_mean", "trial_count"]
    table = markdown_table(rows, columns=columns, labels=("method", "track"), precision=2)
    table = rename_columns(table, {
        "success_rate": "success", "progress": "progress", "edges_climbed": "stairs / edges climbed",
        "edge_count": "of", "fall_rate": "falls", "off_track_rate": "off track",
        "time_to_target_mean": "time to goal [s]", "trial_count": "trials",
    })
    s = report["summary"]

    def cm(value: float | None) -> str:
        return "-" if value is None else f"{100 * value:.0f} cm"

    table += (f"\nHighest single step climbed (success rate >= {report['protocol']['success_threshold']:g}): "
              f"{cm(s['max_step_height_m'])}; by any trial: {cm(s['max_step_height_any_m'])}.\n")
    return table

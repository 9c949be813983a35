"""Success, progress and stairs counting for the terrain tests (pure torch / numpy).

A trial walks along world +x from ``spawn_x`` towards a goal line ``x_target`` on a track
centred at ``y_center`` and ``half_width`` wide. It ends at the first of:

* success: the base reaches ``x >= x_target`` before a fall and within the time limit;
* fall: the env terminates (trunk contact or tilt); the state at that step already belongs to
  the next episode, so the trial's last position is that of the step before;
* off track: the base leaves the track sideways (``|y - y_center| > half_width``);
* time-out: the time limit passes first.

Progress is ``clip((x_max - spawn_x) / (x_target - spawn_x), 0, 1)`` with ``x_max`` the largest
base x reached while the trial ran. A riser or edge at x_e counts as climbed when
``x_max >= x_e + climb_margin``: the base is past it by about half the Go2's hip-to-hip length
(0.2 m), so the hind legs have reached it as well.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

__all__ = ["CLIMB_MARGIN", "TrialTracker", "edges_passed", "highest_step", "summarize_trials"]

CLIMB_MARGIN = 0.2
"""Distance the base must be past a riser for it to count as climbed [m]."""


class TrialTracker:
    """Per-env trial outcome, updated once per policy step.

    Args:
        spawn_x, x_target, y_center: (N,) per-env track geometry [m].
        half_width: half the track width [m].
    """

    def __init__(self, spawn_x: Tensor, x_target: Tensor, y_center: Tensor, half_width: float) -> None:
        self.spawn_x = spawn_x.double()
        self.x_target = x_target.double().to(self.spawn_x.device)
        self.y_center = y_center.double().to(self.spawn_x.device)
        self.half_width = float(half_width)
        n, device = self.spawn_x.shape[0], self.spawn_x.device
        self.active = torch.ones(n, dtype=torch.bool, device=device)
        self.success = torch.zeros_like(self.active)
        self.fell = torch.zeros_like(self.active)
        self.off_track = torch.zeros_like(self.active)
        self.x_max = self.spawn_x.clone()
        self.time_to_target = torch.full((n,), float("nan"), dtype=torch.float64, device=device)

    def update(self, position: Tensor, terminated: Tensor, time_s: float) -> None:
        """Add one step: base ``position`` (N, 3) [m] after the step, ``terminated`` (N,) flags of
        that step, ``time_s`` [s] elapsed at its end."""
        x = position[:, 0].double()
        y = position[:, 1].double()
        fell_now = self.active & terminated.bool()
        self.fell |= fell_now
        self.active &= ~fell_now
        off_now = self.active & ((y - self.y_center).abs() > self.half_width)
        self.off_track |= off_now
        self.active &= ~off_now
        self.x_max = torch.where(self.active, torch.maximum(self.x_max, x), self.x_max)
        reached = self.active & (x >= self.x_target)
        self.success |= reached
        self.time_to_target = torch.where(reached, torch.full_like(self.time_to_target, time_s), self.time_to_target)
        self.active &= ~reached

    @property
    def progress(self) -> Tensor:
        """(N,) float64 in [0, 1]."""
        return ((self.x_max - self.spawn_x) / (self.x_target - self.spawn_x)).clamp(0.0, 1.0)

    def outcomes(self) -> dict[str, np.ndarray]:
        """Per-env numpy arrays: success, fell, off_track, timed_out (bool), progress, x_max [m],
        time_to_target [s] (NaN without success)."""
        timed_out = ~(self.success | self.fell | self.off_track)
        return {
            "success": self.success.cpu().numpy(), "fell": self.fell.cpu().numpy(),
            "off_track": self.off_track.cpu().numpy(), "timed_out": timed_out.cpu().numpy(),
            "progress": self.progress.cpu().numpy(), "x_max": self.x_max.cpu().numpy(),
            "time_to_target": self.time_to_target.cpu().numpy(),
        }


def edges_passed(x_max: np.ndarray, edges: np.ndarray, margin: float = CLIMB_MARGIN) -> np.ndarray:
    """(N,) int: how many of the edges (E,) [m] each trial's ``x_max`` (N,) [m] is past by
    ``margin``, counted in walking order (an edge counts only when every earlier one does)."""
    x_max = np.asarray(x_max, dtype=np.float64).reshape(-1, 1)
    edges = np.sort(np.asarray(edges, dtype=np.float64).reshape(1, -1), axis=1)
    return (x_max >= edges + margin).sum(axis=1).astype(np.int64)


def summarize_trials(outcomes: dict[str, np.ndarray], edges: np.ndarray | None = None) -> dict[str, Any]:
    """Rates and spreads over the trials of one track.

    Returns success_rate, fall_rate, off_track_rate, timeout_rate, progress_mean / progress_std,
    time_to_target_mean [s] (over successes; None without any), trial_count and, for tracks
    with edges, edge_count and edges_climbed_mean / _std / _min / _max.
    """
    n = int(outcomes["success"].size)
    if n == 0:
        raise ValueError("no trials to summarise")
    progress = outcomes["progress"].astype(np.float64)
    times = outcomes["time_to_target"][outcomes["success"]]
    out: dict[str, Any] = {
        "success_rate": float(outcomes["success"].mean()),
        "fall_rate": float(outcomes["fell"].mean()),
        "off_track_rate": float(outcomes["off_track"].mean()),
        "timeout_rate": float(outcomes["timed_out"].mean()),
        "progress_mean": float(progress.mean()),
        "progress_std": float(progress.std()),
        "time_to_target_mean": float(times.mean()) if times.size else None,
        "trial_count": n,
    }
    if edges is not None and len(edges):
        climbed = edges_passed(outcomes["x_max"], edges)
        out.update({
            "edge_count": int(len(edges)),
            "edges_climbed_mean": float(climbed.mean()), "edges_climbed_std": float(climbed.std()),
            "edges_climbed_min": int(climbed.min()), "edges_climbed_max": int(climbed.max()),
        })
    return out


def highest_step(heights: Sequence[float], success_rates: Sequence[float], threshold: float = 0.5) -> float | None:
    """Highest step height [m] whose success rate is at least ``threshold`` (None if none).

    Heights need not be sorted; a lower step that fails does not cap a higher one that passes
    (each height is judged on its own trials).
    """
    passed = [h for h, rate in zip(heights, success_rates) if rate >= threshold]
    return max(passed) if passed else None

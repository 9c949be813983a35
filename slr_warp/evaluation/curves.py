"""Training curves from TensorBoard event files: mean ± std over the runs of each label.

A run is a directory holding ``events.out.tfevents.*`` files (the runner's log dir). Runs are
grouped by a label (``label=path`` on the command line, else the ``algo`` of the run's
``config.json``, else the directory name). Each run's scalar series is linearly interpolated on
the union of the group's iterations, within the run's own range (NaN outside it); the band is
the mean ± std (population) over the runs that cover an iteration.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slr_warp.evaluation.plotting import new_figure, save_figure

__all__ = ["AXIS_LABELS", "DEFAULT_TAGS", "RunCurves", "curves_figure", "group_mean_std", "parse_run_argument",
           "plot_curves", "read_run", "smooth"]

DEFAULT_TAGS = ("episode/reward", "terrain/mean_level")
"""Scalars plotted by default: mean episode reward and mean terrain level."""
AXIS_LABELS = {"episode/reward": "mean episode reward", "terrain/mean_level": "mean terrain level",
               "episode/length": "mean episode length [policy steps]",
               "eval/quick_lvte_norm": "LVTE norm, mean ||e_xy||^2 [m^2/s^2]",
               "eval/quick_lvte_per_component": "LVTE per component [m^2/s^2]",
               "eval/quick_avte": "AVTE [rad^2/s^2]"}
"""The y axis's label of a known scalar (others: the tag)."""
FEW_POINTS = 30
"""A series of at most this many points is drawn as markers with error bars (a band needs two
points to show at all)."""


@dataclass
class RunCurves:
    """The scalar series of one run: tag -> (iterations (T,) int, values (T,) float)."""

    label: str
    path: Path
    series: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


def run_label(path: Path) -> str:
    """``algo`` from the run's config.json, else the directory name."""
    config = path / "config.json"
    if config.is_file():
        try:
            return str(json.loads(config.read_text())["algo"])
        except (ValueError, KeyError):
            pass
    return path.name


def parse_run_argument(text: str) -> tuple[str | None, Path]:
    """``label=path`` -> (label, path); ``path`` -> (None, path)."""
    label, sep, rest = text.partition("=")
    if sep and label and not Path(text).exists():
        return label, Path(rest)
    return None, Path(text)


def read_run(path: str | Path, tags: Sequence[str] = DEFAULT_TAGS, label: str | None = None) -> RunCurves:
    """Read ``tags`` from every event file in ``path`` (not its subdirectories).

    Steps logged twice (a resumed run) keep the last value. Raises FileNotFoundError when
    ``path`` holds no event file.
    """
    from tensorboard.backend.event_processing.event_accumulator import SCALARS, EventAccumulator

    path = Path(path)
    files = sorted(path.glob("events.out.tfevents.*")) if path.is_dir() else []
    if not files:
        raise FileNotFoundError(f"no TensorBoard event files (events.out.tfevents.*) in '{path}'")
    values: dict[str, dict[int, float]] = {tag: {} for tag in tags}
    for file in files:
        accumulator = EventAccumulator(str(file), size_guidance={SCALARS: 0})
        accumulator.Reload()
        available = set(accumulator.Tags().get("scalars", []))
        for tag in tags:
            if tag in available:
                for event in accumulator.Scalars(tag):
                    values[tag][int(event.step)] = float(event.value)
    run = RunCurves(label or run_label(path), path)
    for tag, by_step in values.items():
        if by_step:
            steps = np.array(sorted(by_step), dtype=np.int64)
            run.series[tag] = (steps, np.array([by_step[s] for s in steps], dtype=np.float64))
    return run


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` points (the first points average what exists);
    NaNs are ignored."""
    if window <= 1:
        return values
    out = np.empty_like(values)
    for i in range(values.size):
        chunk = values[max(0, i - window + 1): i + 1]
        finite = chunk[np.isfinite(chunk)]
        out[i] = finite.mean() if finite.size else np.nan
    return out


def group_mean_std(runs: Sequence[RunCurves], tag: str,
                   window: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(iterations (T,), mean (T,), std (T,), run count (T,)) of ``tag`` over ``runs``.

    Empty arrays when no run has the tag.
    """
    series = [run.series[tag] for run in runs if tag in run.series]
    if not series:
        empty = np.zeros(0)
        return empty.astype(np.int64), empty, empty, empty.astype(np.int64)
    steps = np.unique(np.concatenate([s for s, _ in series]))
    table = np.full((len(series), steps.size), np.nan)
    for k, (s, v) in enumerate(series):
        inside = (steps >= s[0]) & (steps <= s[-1])
        table[k, inside] = smooth(np.interp(steps[inside], s, v), window)
    count = np.isfinite(table).sum(0)
    with np.errstate(invalid="ignore"):
        mean = np.nansum(table, 0) / np.maximum(count, 1)
        deviation = np.where(np.isfinite(table), table - mean, 0.0)
        std = np.sqrt((deviation ** 2).sum(0) / np.maximum(count, 1))
    mean[count == 0] = np.nan
    std[count == 0] = np.nan
    return steps, mean, std, count


PANELS_PER_ROW = 4
"""The most panels side by side in a row of the curves figure; more tags share out over rows."""


def plot_curves(runs: Sequence[RunCurves], path: str | Path, tags: Sequence[str] = DEFAULT_TAGS,
                window: int = 1, size_px: tuple[int, int] = (1400, 500)) -> dict[str, Any]:
    """Write :func:`curves_figure` as a PNG at ``path``; returns its summary."""
    figure, summary = curves_figure(runs, tags, window, size_px)
    save_figure(figure, path)
    return summary


def curves_figure(runs: Sequence[RunCurves], tags: Sequence[str] = DEFAULT_TAGS, window: int = 1,
                  size_px: tuple[int, int] = (1400, 500)):
    """(figure, summary): one panel per tag (a shared iteration axis; at most PANELS_PER_ROW
    panels a row, each row ``size_px[1]`` high), one line (mean) and band (± std) per label,
    markers with error bars for series of FEW_POINTS or fewer, one legend for the figure; the
    summary is JSON-ready: per label and tag, the run count and the final mean/std."""
    groups: dict[str, list[RunCurves]] = {}
    for run in runs:
        groups.setdefault(run.label, []).append(run)
    rows = -(-len(tags) // PANELS_PER_ROW)
    columns = -(-len(tags) // rows)  # six tags: two rows of three
    figure = new_figure(size_px[0], size_px[1] * rows)
    figure.set_layout_engine("constrained")  # room for every panel's tick and axis labels
    grid = figure.subplots(rows, columns, squeeze=False, sharex=True)
    axes = list(grid.flat)
    for spare in axes[len(tags):]:
        spare.set_visible(False)
    legend: dict[str, Any] = {}
    summary: dict[str, Any] = {}
    for ax, tag in zip(axes, tags):
        drawn = False
        for k, (label, members) in enumerate(groups.items()):
            steps, mean, std, count = group_mean_std(members, tag, window)
            entry = summary.setdefault(label, {"runs": [str(m.path) for m in members]})
            if steps.size == 0:
                entry[tag] = None
                continue
            colour = f"C{k % 10}"
            runs_with_tag = sum(tag in m.series for m in members)
            name = f"{label} (n={runs_with_tag})"
            if steps.size <= FEW_POINTS:
                ax.errorbar(steps, mean, yerr=std, color=colour, marker="o", markersize=5, capsize=3, label=name)
            else:
                ax.plot(steps, mean, color=colour, label=name)
                ax.fill_between(steps, mean - std, mean + std, color=colour, alpha=0.25, linewidth=0)
            entry[tag] = {"run_count": runs_with_tag, "last_iteration": int(steps[-1]),
                          "final_mean": float(mean[-1]), "final_std": float(std[-1])}
            drawn = True
        ax.set_xlabel("iteration")
        ax.set_ylabel(AXIS_LABELS.get(tag, tag))
        ax.set_title(tag)
        ax.grid(alpha=0.3)
        ax.tick_params(axis="x", labelbottom=True)  # every row names its iterations
        if drawn:
            handles, names = ax.get_legend_handles_labels()
            legend.update((name, handle) for name, handle in zip(names, handles) if name not in legend)
        else:
            ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center")
    figure.suptitle("training curves: mean ± std over runs")
    if legend:  # below the panels, where it hides no curve
        figure.legend(list(legend.values()), list(legend), loc="outside lower center", ncols=min(len(legend), 4),
                      fontsize="small")
    return figure, summary

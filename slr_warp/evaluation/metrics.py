"""Velocity-tracking errors of the SLR paper, LVTE and AVTE, from recorded trajectories.

Inputs are commands and measured base velocities, both unscaled and in the base frame:
``(vx [m/s], vy [m/s], yaw rate [rad/s])``, shape (T, N, 3) for T policy steps of N envs, and a
validity mask (T, N) that is False where a sample must not count (during the settle time, and
from a fall or reset on). Over the valid samples (t, n)::

    LVTE norm          = mean ||v_cmd_xy - v_xy||^2          [m^2/s^2]
    LVTE per component = mean over x, y of (v_cmd - v)^2     = LVTE norm / 2
    AVTE               = mean (w_cmd_z - w_z)^2              [rad^2/s^2]

The paper calls both "MSE between commanded and measured velocity" and does not say whether the
planar MSE sums or averages the two components, so both are given, always labelled: "LVTE norm"
(keys ``lvte_norm...``), the mean of the *squared norm* of the 2-vector error, and "LVTE per
component" (keys ``lvte_per_component...``), half of it. The headline values pool all valid
samples (each weighs the same); per-env values average each env's own valid samples, and their
mean and std over envs (envs without a valid sample are left out) show the spread between envs.
Standard deviations are population ones (``ddof=0``) unless asked otherwise.

Everything here is plain torch/numpy (torch tensors on any device, or numpy arrays), computed in
float64; results are floats and numpy arrays, and ``to_dict`` gives JSON-ready dicts.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

__all__ = [
    "TrackingErrorAccumulator", "TrackingErrors", "aggregate_seeds", "before_first_done",
    "lvte_per_component", "markdown_table", "rename_legacy_lvte_keys", "settle_mask", "squared_errors", "to_jsonable",
    "tracking_errors",
]

ArrayLike = Tensor | np.ndarray


def settle_mask(
    step_count: int, env_count: int, settle_steps: int, device: torch.device | str = "cpu"
) -> Tensor:
    """(T, N) bool: False for the first ``settle_steps`` steps, True after them."""
    if step_count < 0 or env_count < 0 or settle_steps < 0:
        raise ValueError("step_count, env_count and settle_steps must be >= 0")
    steps = torch.arange(step_count, device=device)
    return (steps >= settle_steps).unsqueeze(1).expand(step_count, env_count).clone()


def before_first_done(done: ArrayLike) -> Tensor:
    """(T, N) bool: True until the first step whose ``done`` (T, N) is set, False from it on.

    The state recorded at a done step already belongs to the next episode (the env resets inside
    ``step``), so that step is excluded too.
    """
    done = torch.as_tensor(done).bool()
    return torch.cumsum(done.long(), dim=0) == 0


def squared_errors(command: ArrayLike, velocity: ArrayLike) -> tuple[Tensor, Tensor]:
    """Per-sample squared tracking errors, float64.

    Args:
        command, velocity: (..., 3) commanded and measured (vx, vy, yaw rate) in the base frame.

    Returns:
        (linear, angular), each (...): ``||cmd_xy - v_xy||^2`` [m^2/s^2] and
        ``(cmd_yaw - w_z)^2`` [rad^2/s^2].
    """
    command = torch.as_tensor(command).double()
    velocity = torch.as_tensor(velocity).to(command.device, torch.float64)
    if command.shape != velocity.shape or command.shape[-1] != 3:
        raise ValueError(
            f"command and velocity must both have shape (..., 3), got {tuple(command.shape)} and "
            f"{tuple(velocity.shape)}"
        )
    error = command - velocity
    return error[..., :2].square().sum(-1), error[..., 2].square()


@dataclass(frozen=True)
class TrackingErrors:
    """LVTE/AVTE of one evaluation run (one seed, one command range).

    Attributes:
        lvte_norm, avte: means over all valid samples [m^2/s^2], [rad^2/s^2]; NaN without any.
        lvte_norm_per_env, avte_per_env: (N,) each env's mean over its valid samples; NaN where none.
        valid_count_per_env: (N,) number of valid samples per env.
    """

    lvte_norm: float
    avte: float
    lvte_norm_per_env: np.ndarray
    avte_per_env: np.ndarray
    valid_count_per_env: np.ndarray

    @classmethod
    def from_sums(cls, linear_sum: ArrayLike, angular_sum: ArrayLike, count: ArrayLike) -> TrackingErrors:
        """Build from per-env sums of squared errors (N,) and valid-sample counts (N,)."""
        lin = torch.as_tensor(linear_sum).double().cpu().numpy()
        ang = torch.as_tensor(angular_sum).double().cpu().numpy()
        n = torch.as_tensor(count).long().cpu().numpy()
        total = int(n.sum())
        with np.errstate(invalid="ignore", divide="ignore"):
            lin_env = np.where(n > 0, lin / n, np.nan)
            ang_env = np.where(n > 0, ang / n, np.nan)
        return cls(
            lvte_norm=float(lin.sum() / total) if total else math.nan,
            avte=float(ang.sum() / total) if total else math.nan,
            lvte_norm_per_env=lin_env,
            avte_per_env=ang_env,
            valid_count_per_env=n,
        )

    @property
    def lvte_per_component(self) -> float:
        """The mean over the two planar components: half the LVTE norm [m^2/s^2]."""
        return lvte_per_component(self.lvte_norm)

    @property
    def valid_samples(self) -> int:
        """Number of valid (t, n) samples."""
        return int(self.valid_count_per_env.sum())

    @property
    def valid_envs(self) -> int:
        """Number of envs with at least one valid sample."""
        return int((self.valid_count_per_env > 0).sum())

    def env_stats(self, ddof: int = 0) -> dict[str, float]:
        """Mean and std over envs (with a valid sample) of the per-env values."""
        out = {}
        for key, values in (("lvte_norm", self.lvte_norm_per_env), ("avte", self.avte_per_env)):
            mean, std = _mean_std(values[~np.isnan(values)], ddof)
            out[f"{key}_env_mean"], out[f"{key}_env_std"] = mean, std
        return out

    def to_dict(self, per_env: bool = False, ddof: int = 0) -> dict[str, Any]:
        """JSON-ready summary; ``per_env`` adds the (N,) arrays as lists (NaN as None)."""
        out: dict[str, Any] = {"lvte_norm": self.lvte_norm, "lvte_per_component": self.lvte_per_component,
                               "avte": self.avte, **self.env_stats(ddof)}
        out["valid_samples"], out["valid_envs"] = self.valid_samples, self.valid_envs
        if per_env:
            out["lvte_norm_per_env"] = self.lvte_norm_per_env
            out["avte_per_env"] = self.avte_per_env
            out["valid_count_per_env"] = self.valid_count_per_env
        return to_jsonable(out)


def tracking_errors(
    command: ArrayLike, velocity: ArrayLike, valid: ArrayLike | None = None
) -> TrackingErrors:
    """LVTE/AVTE of recorded trajectories.

    Args:
        command: (T, N, 3) commanded (vx, vy, yaw rate), m/s and rad/s, base frame, unscaled.
        velocity: (T, N, 3) measured base (vx, vy, yaw rate) in the base frame.
        valid: (T, N) bool, True where the sample counts; all True when ``None``.
    """
    linear, angular = squared_errors(command, velocity)
    if linear.dim() != 2:
        raise ValueError(f"expected trajectories of shape (T, N, 3), got {tuple(linear.shape)} + (3,)")
    mask = _mask(valid, linear)
    zero = torch.zeros((), dtype=torch.float64, device=linear.device)
    return TrackingErrors.from_sums(
        torch.where(mask, linear, zero).sum(0), torch.where(mask, angular, zero).sum(0), mask.sum(0)
    )


class TrackingErrorAccumulator:
    """Per-env running sums for evaluation loops that do not keep whole trajectories.

    Call :meth:`update` once per policy step; :meth:`result` equals :func:`tracking_errors` on the
    stacked steps.
    """

    def __init__(self, env_count: int, device: torch.device | str = "cpu") -> None:
        self.env_count = env_count
        self.device = torch.device(device)
        self.reset()

    def reset(self) -> None:
        """Forget all samples."""
        self.linear_sum = torch.zeros(self.env_count, dtype=torch.float64, device=self.device)
        self.angular_sum = torch.zeros_like(self.linear_sum)
        self.count = torch.zeros(self.env_count, dtype=torch.int64, device=self.device)

    def update(self, command: ArrayLike, velocity: ArrayLike, valid: ArrayLike | None = None) -> None:
        """Add one step: command/velocity (N, 3), valid (N,) bool (all True when ``None``)."""
        linear, angular = squared_errors(command, velocity)
        if linear.shape != (self.env_count,):
            raise ValueError(f"expected (N, 3) with N = {self.env_count}, got {tuple(linear.shape)} + (3,)")
        mask = _mask(valid, linear).to(self.device)
        self.linear_sum += torch.where(mask, linear.to(self.device), 0.0)
        self.angular_sum += torch.where(mask, angular.to(self.device), 0.0)
        self.count += mask.long()

    def result(self) -> TrackingErrors:
        """LVTE/AVTE of everything added since the last reset."""
        return TrackingErrors.from_sums(self.linear_sum, self.angular_sum, self.count)


def aggregate_seeds(
    per_seed: Sequence[TrackingErrors | Mapping[str, Any]], ddof: int = 0
) -> dict[str, Any]:
    """Mean and std over seeds of the per-seed headline LVTE/AVTE (JSON-ready).

    Returns ``{"lvte_norm_mean", "lvte_norm_std", "lvte_per_component_mean",
    "lvte_per_component_std", "avte_mean", "avte_std", "seed_count", "lvte_norm_per_seed",
    "lvte_per_component_per_seed", "avte_per_seed"}`` (per component: half the norm's). Seeds
    with a NaN value are kept (the mean is then NaN, on purpose).
    """
    if not per_seed:
        raise ValueError("aggregate_seeds needs at least one seed")
    out: dict[str, Any] = {}
    for key in ("lvte_norm", "avte"):
        values = np.array([_metric(result, key) for result in per_seed], dtype=np.float64)
        out[f"{key}_mean"], out[f"{key}_std"] = _mean_std(values, ddof)
        out[f"{key}_per_seed"] = values
        if key == "lvte_norm":
            for stat in ("mean", "std", "per_seed"):
                out[f"lvte_per_component_{stat}"] = lvte_per_component(out[f"lvte_norm_{stat}"])
    out["seed_count"] = len(per_seed)
    return to_jsonable(out)


def markdown_table(
    results: Mapping[str | tuple[str, ...], Mapping[str, Any]],
    columns: Sequence[str] | None = None,
    labels: str | Sequence[str] | None = None,
    precision: int = 3,
) -> str:
    """A Markdown table: one row per entry of ``results``, one column per scalar metric.

    ``results`` maps a row label (``"slr [-1, 1]"``, or a tuple such as ``("slr", "[-1, 1]")`` for
    several label columns) to a metrics dict (``TrackingErrors.to_dict()``, ``aggregate_seeds``).
    A pair ``x_mean``/``x_std`` becomes one column ``x`` shown as ``mean ± std``. ``columns``
    picks and orders the metric columns (default: every scalar metric in first-seen order);
    ``labels`` names the label columns (default ``"run"``, or ``("method", "range")`` for 2-tuple
    keys). Missing, None and NaN values show as ``-``.
    """
    rows = [((key,) if isinstance(key, str) else tuple(key), metrics) for key, metrics in results.items()]
    width = len(rows[0][0]) if rows else 1
    if any(len(label) != width for label, _ in rows):
        raise ValueError("all row labels must have the same number of parts")
    if labels is None:
        labels = ("method", "range") if width == 2 else ("run",) * width
    labels = (labels,) if isinstance(labels, str) else tuple(labels)
    if len(labels) != width:
        raise ValueError(f"{len(labels)} label names for row labels of {width} parts")
    columns = list(columns) if columns is not None else _scalar_columns([m for _, m in rows])
    header = [*labels, *(_header(c) for c in columns)]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    for label, metrics in rows:
        cells = [_escape(str(part)) for part in label]
        cells += [_cell(metrics, column, precision) for column in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def to_jsonable(value: Any) -> Any:
    """Numpy/torch values to plain Python (lists, floats, ints); NaN and inf become None."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, Tensor):
        value = value.detach().cpu().numpy()
    if isinstance(value, np.ndarray):
        return [to_jsonable(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def lvte_per_component(lvte_norm):
    """The LVTE per component of an LVTE norm (a number, or an array of them): half of it (None,
    no valid sample, stays None)."""
    return None if lvte_norm is None else lvte_norm / 2.0


_LEGACY_LVTE = re.compile(r"^(standing_)?lvte(_component)?(_mean|_std|_per_seed|_per_env|_env_mean|_env_std)?$")


def rename_legacy_lvte_keys(data: Any) -> Any:
    """``data`` (JSON-like) with the keys of results written before LVTE was labelled renamed:
    ``lvte...`` (the norm) to ``lvte_norm...``, ``lvte_component...`` to ``lvte_per_component...``,
    ``standing_lvte`` to ``standing_lvte_norm``; everything else as it was."""
    if isinstance(data, Mapping):
        out = {}
        for key, value in data.items():
            match = _LEGACY_LVTE.match(key) if isinstance(key, str) else None
            if match:
                standing, component, stat = match.groups()
                key = f"{standing or ''}lvte_{'per_component' if component else 'norm'}{stat or ''}"
            out[key] = rename_legacy_lvte_keys(value)
        return out
    if isinstance(data, list):
        return [rename_legacy_lvte_keys(v) for v in data]
    return data


# ----------------------------------------------------------------------------- helpers
_HEADERS = {"lvte_norm": "LVTE norm", "lvte_per_component": "LVTE per component", "avte": "AVTE"}


def _header(column: str) -> str:
    """``lvte_norm [-1, 1]`` -> ``LVTE norm [-1, 1]``: the metric's name, then any qualifier."""
    stem, space, rest = column.partition(" ")
    return _HEADERS.get(stem, stem) + space + rest


def _mask(valid: ArrayLike | None, like: Tensor) -> Tensor:
    if valid is None:
        return torch.ones_like(like, dtype=torch.bool)
    mask = torch.as_tensor(valid, device=like.device).bool()
    if mask.shape != like.shape:
        raise ValueError(f"valid must have shape {tuple(like.shape)}, got {tuple(mask.shape)}")
    return mask


def _mean_std(values: np.ndarray, ddof: int) -> tuple[float, float]:
    if values.size == 0:
        return math.nan, math.nan
    std = float(np.std(values, ddof=ddof)) if values.size > ddof else math.nan
    return float(np.mean(values)), std


def _metric(result: TrackingErrors | Mapping[str, Any], key: str) -> float:
    value = getattr(result, key) if isinstance(result, TrackingErrors) else result[key]
    return math.nan if value is None else float(value)


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, (int, float, np.generic)) or (
        isinstance(value, Tensor) and value.dim() == 0
    )


def _scalar_columns(all_metrics: Sequence[Mapping[str, Any]]) -> list[str]:
    keys: list[str] = []
    for metrics in all_metrics:
        keys += [k for k, v in metrics.items() if _is_scalar(v) and k not in keys]
    columns = []
    for key in keys:
        stem = key[: -len("_mean")] if key.endswith("_mean") else None
        if stem is not None and f"{stem}_std" in keys:
            key = stem
        elif key.endswith("_std") and f"{key[: -len('_std')]}_mean" in keys:
            continue
        if key not in columns:
            columns.append(key)
    return columns


def _cell(metrics: Mapping[str, Any], column: str, precision: int) -> str:
    if column not in metrics and f"{column}_mean" in metrics:
        mean = _format(metrics[f"{column}_mean"], precision)
        std = _format(metrics.get(f"{column}_std"), precision)
        return mean if "-" in (mean, std) else f"{mean} ± {std}"
    return _format(metrics.get(column), precision)


def _format(value: Any, precision: int) -> str:
    if isinstance(value, Tensor):
        value = value.item()
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, bool) or isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{precision}f}"
    return _escape(str(value))


def _escape(text: str) -> str:
    return text.replace("|", "\\|")

"""The command script of ``slr-eval play``: (vx, vy, yaw rate) segments, each held for a time.

Plain Python (no torch or simulator), so that the command line checks ``--command`` first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class CommandSegment:
    """Command (vx [m/s], vy [m/s], yaw rate [rad/s]) held for ``duration_s`` seconds."""

    vx: float
    vy: float
    yaw_rate: float
    duration_s: float

    def __post_init__(self) -> None:
        for name in ("vx", "vy", "yaw_rate", "duration_s"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"a command segment needs finite values, got {name} = {getattr(self, name)}")
        if not self.duration_s > 0.0:
            raise ValueError(f"a command segment needs a positive duration, got {self.duration_s}")


DEFAULT_SCRIPT: tuple[CommandSegment, ...] = (
    CommandSegment(0.6, 0.0, 0.0, 4.0),
    CommandSegment(0.4, 0.0, 0.8, 3.0),
    CommandSegment(0.0, 0.4, 0.0, 3.0),
    CommandSegment(0.0, 0.0, 0.0, 2.0),
)
"""Walk forward, turn left while walking, side-step left, stand (12 s)."""


def parse_segment(text: str) -> CommandSegment:
    """``"vx,vy,yaw_rate:seconds"`` (e.g. ``"0.5,0,0:3"``) -> CommandSegment."""
    command, sep, seconds = text.partition(":")
    parts = command.split(",")
    if not sep or len(parts) != 3:
        raise ValueError(f"bad command segment {text!r}: expected vx,vy,yaw_rate:seconds (e.g. 0.5,0,0:3)")
    try:
        return CommandSegment(float(parts[0]), float(parts[1]), float(parts[2]), float(seconds))
    except ValueError as exc:
        raise ValueError(f"bad command segment {text!r}: {exc}") from exc

"""Checks of command-line values shared by the tools, with messages that name the flag."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

# rule -> (test, wording)
RULES = {
    ">0": (lambda v: v > 0, "> 0"),
    ">=0": (lambda v: v >= 0, ">= 0"),
    ">=1": (lambda v: v >= 1, ">= 1"),
}


def number_problems(values: dict[str, tuple[object, str]]) -> list[str]:
    """``{flag: (value, rule)}`` -> messages for the values that break their rule (None is skipped;
    NaN and infinities always break it): "FLAG must be >= 1, got 0", "FLAG must be finite, got nan"."""
    problems = []
    for flag, (value, rule) in values.items():
        if value is None:
            continue
        items = value if isinstance(value, (list, tuple)) else [value]
        test, wording = RULES[rule]
        bad = [v for v in items if not (math.isfinite(v) and test(v))]
        if bad:
            need = wording if math.isfinite(bad[0]) else "finite"
            problems.append(f"{flag} must be {need}, got {bad[0]}")
    return problems


def unwritable(folder: str | Path) -> str | None:
    """Why files cannot be written into ``folder`` (created if missing), or None if they can."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write_test_", dir=folder)  # unique: processes may probe at once
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def output_problems(folders: dict[str, str | Path | None]) -> list[str]:
    """``{flag: output folder}`` -> a message for each folder that cannot be written (None is
    skipped), naming the flag."""
    problems = []
    for flag, folder in folders.items():
        why = unwritable(folder) if folder else None
        if why:
            problems.append(f"{flag}: cannot write to '{folder}': {why}")
    return problems

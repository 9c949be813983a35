"""Checks of command-line values shared by the commands, with messages that name the flag.

Imports nothing of the project, so that every command line (``slr_warp.cli``, the terrain CLI,
the tools) can use it."""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import zipfile
from pathlib import Path

# rule -> (test, wording)
RULES = {
    ">0": (lambda v: v > 0, "> 0"),
    ">=0": (lambda v: v >= 0, ">= 0"),
    ">=1": (lambda v: v >= 1, ">= 1"),
    ">=16": (lambda v: v >= 16, ">= 16"),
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


def unwritable(folder: str | Path, keep: bool = True) -> str | None:
    """Why files cannot be written into ``folder``, or None if they can. A missing folder is
    created; with ``keep=False`` the folders made for the test are removed again (for commands
    that still check other input before they write)."""
    folder = Path(folder)
    missing = [p for p in (folder, *folder.parents) if not p.exists()]
    blocking = next((p for p in (folder, *folder.parents) if p.exists()), None)
    if blocking is not None and not blocking.is_dir():
        return f"'{blocking}' is a file, not a folder"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write_test_", dir=folder)  # unique: processes may probe at once
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return exc.strerror or str(exc)
    finally:
        if not keep:
            for made in missing:  # deepest first
                with contextlib.suppress(OSError):
                    made.rmdir()
    return None


def output_problems(folders: dict[str, str | Path | None], keep: bool = True) -> list[str]:
    """``{flag: output folder}`` -> a message for each folder that cannot be written (None is
    skipped), naming the flag; ``keep`` as in :func:`unwritable`."""
    problems = []
    for flag, folder in folders.items():
        why = unwritable(folder, keep) if folder else None
        if why:
            problems.append(f"{flag}: cannot write to '{folder}': {why}")
    return problems


def output_file_problems(files: dict[str, str | Path | None], keep: bool = True) -> list[str]:
    """``{flag: output file}`` -> a message for each file that cannot be written: a folder stands
    where it goes, or its folder cannot be written (:func:`output_problems`). None is skipped."""
    problems = []
    for flag, path in files.items():
        if path is None:
            continue
        path = Path(path)
        if path.is_dir():
            problems.append(f"{flag} '{path}' is a folder: give a file name inside it")
        else:
            problems += output_problems({flag: path.resolve().parent}, keep)
    return problems


def input_problems(paths: dict[str, str | Path | None], want: str = "file") -> list[str]:
    """``{what: path}`` -> a message for each path that is missing or not a ``want``: "file",
    "folder" or "torch file" (a file ``torch.save`` or TorchScript wrote: a zip archive; read
    without torch). None is skipped. A folder given for a file is told which files to pass."""
    problems = []
    for what, path in paths.items():
        if path is None:
            continue
        path = Path(path)
        if not path.exists():
            problems.append(f"{what} '{path}' does not exist")
        elif want != "folder" and path.is_dir():
            found = sorted(path.glob("model_*.pt"), key=lambda p: p.stat().st_mtime)
            hint = f"one of its model_N.pt checkpoints, e.g. {found[-1]}" if found else "a file"
            problems.append(f"{what} '{path}' is a folder: pass {hint}")
        elif want == "folder" and not path.is_dir():
            problems.append(f"{what} '{path}' is not a folder")
        elif want == "torch file" and not zipfile.is_zipfile(path):
            problems.append(f"{what} '{path}' is not a torch checkpoint or TorchScript file (those are zip archives)")
    return problems


"""Progress bars for the evaluation loops, shown by the commands and silent in library use.

The loops call :func:`progress` with their length and advance it once per policy step; nothing
is drawn unless a command called :func:`show_progress` (on a terminal, a rich bar on stderr that
disappears when done; elsewhere nothing).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

__all__ = ["progress", "show_progress"]

_console: Console | None = None


def show_progress(console: Console | None = None) -> None:
    """Draw the evaluation loops' progress on ``console`` (default: stderr)."""
    global _console
    _console = console or Console(stderr=True)


@contextlib.contextmanager
def progress(description: str, total: int) -> Iterator[Callable[[int], None]]:
    """Yields ``advance(steps=1)`` for a loop of ``total`` steps."""
    if _console is None:
        yield lambda steps=1: None
        return
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TimeRemainingColumn())
    with Progress(*columns, console=_console, transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda steps=1: bar.advance(task, steps)

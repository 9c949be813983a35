"""Stop a run cleanly on SIGINT or SIGTERM: both raise KeyboardInterrupt, so the runner writes a checkpoint.

A process started in the background by a non-interactive shell (``nohup ... &``) inherits an
ignored SIGINT, and batch schedulers stop jobs with SIGTERM; without this, neither would leave a
checkpoint behind.
"""

from __future__ import annotations

import contextlib
import signal
import threading


class StopSignal:
    """The stop signal received inside the block, if any: ``signum`` (None while none came) and
    ``exit_code``, the shell's 128 + signal number (130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self) -> None:
        self.signum: int | None = None

    @property
    def exit_code(self) -> int | None:
        return None if self.signum is None else 128 + self.signum


@contextlib.contextmanager
def interrupt_on_stop_signals():
    """Inside the block, SIGINT and SIGTERM raise KeyboardInterrupt in the main thread; yields a
    :class:`StopSignal` that tells which one came."""
    received = StopSignal()
    if threading.current_thread() is not threading.main_thread():
        yield received
        return

    def interrupt(signum, frame):
        received.signum = signum
        raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    previous = {s: signal.signal(s, interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield received
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)

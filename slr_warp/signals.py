"""Stop a run cleanly on SIGINT or SIGTERM.

A process started in the background by a non-interactive shell (``nohup ... &``) inherits an
ignored SIGINT, and batch schedulers stop jobs with SIGTERM; without this, neither would leave a
checkpoint behind. By default both raise KeyboardInterrupt at once; with ``defer=True`` the first
one is only recorded, so that a training loop can stop at its next iteration boundary with a
consistent checkpoint, and a second one raises KeyboardInterrupt at once (no checkpoint).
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
def interrupt_on_stop_signals(defer: bool = False):
    """Inside the block, SIGINT and SIGTERM raise KeyboardInterrupt in the main thread (with
    ``defer``, from the second signal on); yields a :class:`StopSignal` that tells which came."""
    received = StopSignal()
    if threading.current_thread() is not threading.main_thread():
        yield received
        return

    def interrupt(signum, frame):
        first = received.signum is None
        received.signum = received.signum or signum  # the exit code follows the first signal
        if defer and first:
            return
        raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    previous = {s: signal.signal(s, interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield received
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)

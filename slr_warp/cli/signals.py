"""Stop a run cleanly on SIGINT or SIGTERM: both raise KeyboardInterrupt, so the runner writes a checkpoint.

A process started in the background by a non-interactive shell (``nohup ... &``) inherits an
ignored SIGINT, and batch schedulers stop jobs with SIGTERM; without this, neither would leave a
checkpoint behind.
"""

from __future__ import annotations

import contextlib
import signal
import threading


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


@contextlib.contextmanager
def interrupt_on_stop_signals():
    """Inside the block, SIGINT and SIGTERM raise KeyboardInterrupt in the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)

"""Stop a command cleanly on SIGINT or SIGTERM.

A process started in the background by a non-interactive shell (``nohup ... &``) inherits an
ignored SIGINT, and batch schedulers stop jobs with SIGTERM; without a handler, neither would
leave a checkpoint behind, and SIGTERM would end the process without a word. Inside
:func:`interrupt_on_stop_signals` both raise KeyboardInterrupt at once, except inside
``stop.deferred()`` (a training loop): there the first one is only recorded, so that the loop can
stop at its next iteration boundary with a consistent checkpoint, and a second one raises at once.
:func:`run_command` runs a command's body that way and turns a stop into the word "stopped" and the
shell's status (130 for Ctrl-C, 143 for SIGTERM). Imports nothing of the project.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Callable

__all__ = ["StopSignal", "interrupt_on_stop_signals", "run_command"]


class StopSignal:
    """The stop signal received inside the block, if any: ``signum`` (None while none came) and
    ``exit_code``, the shell's 128 + signal number (130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self, defer: bool = False) -> None:
        self.signum: int | None = None
        self.defer = defer

    @property
    def exit_code(self) -> int | None:
        return None if self.signum is None else 128 + self.signum

    @contextlib.contextmanager
    def deferred(self):
        """Inside, a first signal is only recorded (the caller stops at its next boundary); a
        second one raises KeyboardInterrupt at once."""
        before, self.defer = self.defer, True
        try:
            yield self
        finally:
            self.defer = before


@contextlib.contextmanager
def interrupt_on_stop_signals(defer: bool = False):
    """Inside the block, SIGINT and SIGTERM raise KeyboardInterrupt in the main thread (with
    ``defer``, or inside ``deferred()``, from the second signal on); yields a :class:`StopSignal`
    that tells which came."""
    received = StopSignal(defer)
    if threading.current_thread() is not threading.main_thread():
        yield received
        return

    def interrupt(signum, frame):
        first = received.signum is None
        received.signum = received.signum or signum  # the exit code follows the first signal
        if received.defer and first:
            return
        raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    previous = {s: signal.signal(s, interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield received
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def run_command(body: Callable[[StopSignal], int], prog: str) -> int:
    """``body(stop)``'s exit status, with SIGINT and SIGTERM as stops (see the module). A stop
    that ends the body prints "PROG: stopped" and gives 128 + the signal's number; the body cleans
    up what it was writing on the way out (``finally``), so nothing is left half-written."""
    with interrupt_on_stop_signals() as stop:
        try:
            return body(stop)
        except KeyboardInterrupt:
            pass
        except Exception as exc:  # a stop turned into another error on its way out (a C extension's import)
            if stop.signum is None or not _interrupted(exc):
                raise
    print(f"{prog}: stopped", file=sys.stderr)
    return stop.exit_code or 130


def _interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while a KeyboardInterrupt was on its way (its cause or context)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False

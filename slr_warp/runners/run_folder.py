"""A run folder holds one run: locked while a process writes it, never mixed with another run.

The lock is ``fcntl.flock`` on ``FOLDER/.lock``, which holds the owner's process id and host: a
second process is refused while the owner lives, and the kernel drops the lock when the owner
ends, however it ends, so the lock of a killed run is taken over by the next one. What a folder
may receive: a new run only an empty folder (no ``config.json``, no checkpoint); a resumed run its
own checkpoint's folder, unless that holds checkpoints of later iterations (judged by the
iteration stored in the checkpoint, not its file name) or another run's ``config.json``.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
import time
from pathlib import Path

from slr_warp.runners.checkpoint import checkpoints_by_iteration, run_differences

__all__ = ["LOCK_NAME", "FolderInUse", "RunLock", "held_run", "new_run_problem", "resume_problem"]

LOCK_NAME = ".lock"


class FolderInUse(RuntimeError):
    """Another live process holds the folder's lock (one line: who, and what to do)."""


class RunLock:
    """The exclusive lock of ``folder`` (made if missing) for this process; a context manager.

    ``what`` names the folder in the refusal (``--log-dir runs/a``)."""

    def __init__(self, folder: str | Path, what: str | None = None):
        self.folder = Path(folder)
        self.what = what or f"'{self.folder}'"
        self._fd: int | None = None

    @property
    def path(self) -> Path:
        return self.folder / LOCK_NAME

    def acquire(self) -> RunLock:
        """Take the lock; raises :class:`FolderInUse` while a live process holds it."""
        self.folder.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                owner = os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"
                os.close(fd)
                raise FolderInUse(f"{self.what} is in use by {owner}: wait for that run to end, or pass another "
                                  "folder") from None
            try:  # the owner may have removed the file between our open and our lock: lock the one there now
                if os.stat(self.path).st_ino == os.fstat(fd).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"process {os.getpid()} on {socket.gethostname()} (since "
                      f"{time.strftime('%Y-%m-%d %H:%M:%S')})\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        """Give the lock up and remove its file (nothing else of the folder is touched)."""
        if self._fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        fcntl.flock(self._fd, fcntl.LOCK_UN)
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def held_run(folder: str | Path) -> list[str]:
    """The names of the files that make ``folder`` a run's: its ``config.json`` and checkpoints."""
    folder = Path(folder)
    names = ["config.json"] if (folder / "config.json").is_file() else []
    return names + [path.name for path in checkpoints_by_iteration(folder).values()]


def _listed(names: list[str]) -> str:
    """The first two of a held run's files, for a message."""
    return ", ".join(names[:2]) + (", ..." if len(names) > 2 else "")


def new_run_problem(log_dir: Path) -> str | None:
    """Why a new run may not be written into ``log_dir`` (it holds a run already), or None."""
    held = held_run(log_dir)
    if not held:
        return None
    return (f"--log-dir {log_dir} already holds a run ({_listed(held)}): pass --resume {log_dir}/model_N.pt to "
            "continue it, or another --log-dir for a new run")


def resume_problem(checkpoint: Path, iteration: int, saved_config: str, log_dir: Path, config) -> str | None:
    """Why resuming ``checkpoint`` (which stores ``iteration`` and ``saved_config``, its run's
    config JSON) into ``log_dir`` would overwrite or mix another run's files, or None.
    ``config`` is the resumed run's TrainConfig."""
    import json

    own = log_dir.resolve() == checkpoint.resolve().parent
    held = held_run(log_dir)
    if not own and held:
        return (f"--log-dir {log_dir} holds another run ({_listed(held)}): "
                f"resuming {checkpoint} there would mix the two runs' files; pass a new --log-dir")
    folder_config = log_dir / "config.json"
    if folder_config.is_file():
        try:
            theirs = json.loads(folder_config.read_text())
        except ValueError:
            return f"{folder_config} is not readable JSON: pass a new --log-dir for {checkpoint.name}'s run"
        differ = run_differences(theirs, json.loads(saved_config), config.algo)
        if differ:
            return (f"{folder_config} belongs to another run than {checkpoint.name} ({differ[0]}): pass a new "
                    "--log-dir")
    later = [path for it, path in checkpoints_by_iteration(log_dir).items() if it > iteration]
    if later:
        return (f"{log_dir} holds later checkpoints ({later[-1].name}) than {checkpoint.name} (iteration {iteration}): "
                f"resuming it there would overwrite them; pass --log-dir NEW_FOLDER to branch off from "
                f"{checkpoint.name}, or --resume {later[-1]}")
    return None

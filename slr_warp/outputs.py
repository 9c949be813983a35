"""The files a command writes: each one whole, and never over a file it did not write itself.

Atomic writes (:func:`replace_atomically`): a file is written to a temporary name beside it and
renamed over it, so a reader, a stop or a kill sees the old file or the new one.

Ownership: every folder a command writes reports into keeps a ledger, ``.slr_outputs.json``
(file name -> the command that wrote it, e.g. ``slr-eval velocity``). Before any work a command
asks :func:`overwrite_problems` about its outputs: an existing file may be replaced only when the
ledger says this command wrote it (a rerun); a checkpoint, another command's report or a file of
the user's is refused. :class:`Staged` writes a command's outputs into a hidden folder beside
their places and moves them there together once the command has finished; a stop or an error on
the way leaves every old file as it was. Imports nothing of the project.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Callable, Mapping
from pathlib import Path

__all__ = ["LEDGER", "Staged", "empty_folders_removed", "overwrite_problems", "record_written", "replace_atomically",
           "write_text_atomic"]

LEDGER = ".slr_outputs.json"

_TORCH_WRITE_FAILURES = ("inline_container", "PytorchStreamWriter", "file write failed")
"""How torch's archive writer words a failed write (a full disk) in the RuntimeError it raises."""


def replace_atomically(path: str | Path, write: Callable[[str], object]) -> None:
    """Call ``write(tmp_path)`` on a temporary file beside ``path``, then rename it over ``path``
    (readers see the old file or the new one, never a partial one). A write that fails (a full
    disk) raises OSError "cannot write PATH: why", with no temporary file left."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OSError(f"cannot write {path}: {exc.strerror or exc}") from exc
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; files get the modes open() would give
        os.replace(tmp, path)
    except OSError as exc:
        raise OSError(f"cannot write {path}: {exc.strerror or exc}") from exc
    except RuntimeError as exc:
        if not any(word in str(exc) for word in _TORCH_WRITE_FAILURES):
            raise
        raise OSError(f"cannot write {path}: torch's writer failed ({str(exc).strip().splitlines()[0][:120]}); "
                      "is the disk full?") from exc
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(path: str | Path, text: str, writer: str | None = None) -> None:
    """Write ``text`` to ``path`` atomically; with ``writer`` (the command), note in the folder's
    ledger that it wrote the file (so that its rerun may replace it)."""
    replace_atomically(path, lambda tmp: Path(tmp).write_text(text))
    if writer is not None:
        record_written({path: writer})


def _ledger(folder: Path) -> dict[str, str]:
    try:
        data = json.loads((folder / LEDGER).read_text())
    except (OSError, ValueError):
        return {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


def record_written(files: Mapping[str | Path, str]) -> None:
    """Note in each folder's ledger that ``files`` (path -> writer) were written by their writer."""
    by_folder: dict[Path, dict[str, str]] = {}
    for path, writer in files.items():
        by_folder.setdefault(Path(path).parent, {})[Path(path).name] = writer
    for folder, entries in by_folder.items():
        write_text_atomic(folder / LEDGER, json.dumps({**_ledger(folder), **entries}, indent=1, sort_keys=True) + "\n")


def overwrite_problems(files: Mapping[str | Path, str]) -> list[str]:
    """``{output path: the command that writes it}`` -> a message for each path that holds
    something this command did not write (a folder, a file the ledger does not give it)."""
    problems = []
    ledgers: dict[Path, dict[str, str]] = {}
    for path, writer in files.items():
        path = Path(path)
        if path.is_dir():
            problems.append(f"'{path}' is a folder: give the output another name")
        elif path.exists() or path.is_symlink():
            owner = ledgers.setdefault(path.parent, _ledger(path.parent)).get(path.name)
            if owner != writer:
                by = f"{owner}'s" if owner else f"not written by {writer}"
                problems.append(f"'{path}' exists and is {by}: {writer} replaces only files it wrote itself; "
                                "give the output another name or folder")
    return problems


@contextlib.contextmanager
def empty_folders_removed(folder: str | Path):
    """Inside, ``folder`` and its missing parents may be made; on the way out, however the block
    ends, those of them that stayed empty are removed (a command refused or stopped before it
    wrote anything leaves no folder)."""
    folder = Path(folder)
    made = [p for p in (folder, *folder.parents) if not p.exists()]  # deepest first
    try:
        yield
    finally:
        for path in made:
            if path.is_dir() and not any(path.iterdir()):
                path.rmdir()


@contextlib.contextmanager
def _signals_held():
    """SIGINT and SIGTERM wait until the block has ended (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    before = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


class Staged:
    """A command's outputs written out of sight and put in place together (a context manager).

    ``files``: final path -> the command that writes it. Inside the block the command writes
    ``staged.path(final)`` (same name, in a hidden folder inside the final folder, which is made if
    missing); on a normal exit each staged file is moved over its final path (stop signals wait
    meanwhile) and recorded in its folder's ledger. On an error or a stop the staged files go, no
    final file changes, and folders made for the outputs are removed if they stayed empty.
    """

    def __init__(self, files: Mapping[str | Path, str]):
        self.files = {Path(p): writer for p, writer in files.items()}
        self._staging: dict[Path, Path] = {}
        self._made: list[Path] = []

    def path(self, final: str | Path) -> Path:
        final = Path(final)
        return self._staging[final.parent] / final.name

    def folder(self, final_folder: str | Path) -> Path:
        """The staging folder of ``final_folder`` (for writers that take a folder)."""
        return self._staging[Path(final_folder)]

    def __enter__(self) -> Staged:
        for final in self.files:
            folder = final.parent
            if folder not in self._staging:
                self._made += [p for p in (folder, *folder.parents) if not p.exists()]
                folder.mkdir(parents=True, exist_ok=True)
                self._staging[folder] = Path(tempfile.mkdtemp(prefix=".staging-", dir=folder))
        return self

    def __exit__(self, kind, exc, tb) -> None:
        try:
            if kind is None:
                self._commit()
        finally:
            for staging in self._staging.values():
                shutil.rmtree(staging, ignore_errors=True)
            if kind is not None:
                for made in sorted(self._made, key=lambda p: len(p.parts), reverse=True):
                    with contextlib.suppress(OSError):
                        made.rmdir()

    def _commit(self) -> None:
        moves = [(self.path(final), final, writer) for final, writer in self.files.items() if self.path(final).exists()]
        problems = overwrite_problems({final: writer for _, final, writer in moves})
        if problems:  # something appeared in their place while the command ran
            raise OSError(problems[0])
        with _signals_held():
            for staged, final, _ in moves:
                os.replace(staged, final)
            record_written({final: writer for _, final, writer in moves})


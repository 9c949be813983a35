"""Device selection with errors that say what to change."""

from __future__ import annotations

import contextlib

import warp as wp

from slr_warp.envs.config import CUDA_STREAMS


class DeviceError(RuntimeError):
    """The requested device cannot be used."""


def resolve_device(name: str) -> str:
    """Return a Warp/torch device string ("cpu" or "cuda:N") for ``name``.

    Raises DeviceError when CUDA is asked for on a machine without a usable GPU.
    """
    import torch

    name = name.strip().lower()
    if name == "cpu":
        return "cpu"
    if name == "cuda" or name.startswith("cuda:"):
        suffix = name.split(":", 1)[1] if ":" in name else "0"
        if not suffix.isdigit():
            raise DeviceError(f"--device {name}: use cuda or cuda:N with N a GPU index (0, 1, ...)")
        index = int(suffix)
        # torch first: without a CUDA torch Warp is not asked (starting Warp prints its banner)
        torch_cuda = torch.cuda.is_available()
        warp_cuda = torch_cuda and wp.is_cuda_available()
        if not warp_cuda:
            seen = "torch sees no CUDA device" if not torch_cuda else "torch sees CUDA, Warp does not"
            raise DeviceError(
                f"--device {name} was requested but no CUDA GPU is usable here ({seen}). "
                "Run with --device cpu, or on a machine with an NVIDIA GPU and a CUDA build of torch."
            )
        count = wp.get_cuda_device_count()
        if index >= count:
            raise DeviceError(f"--device {name}: only {count} CUDA device(s) present (cuda:0..cuda:{count - 1})")
        return f"cuda:{index}"
    raise DeviceError(f"unknown device '{name}': use 'cpu', 'cuda' or 'cuda:N'")


def start_device(name: str, verbose: bool = False) -> tuple[str | None, str | None]:
    """Hide Warp's start-up messages (unless ``verbose``) and resolve the device ``name``:
    ``(device, None)``, or ``(None, the one-line error)`` for a device that cannot be used."""
    if not verbose:
        hide_warp_messages()
    try:
        return resolve_device(name), None
    except DeviceError as exc:
        return None, str(exc)


def hide_warp_messages() -> None:
    """Show only Warp's warnings and errors: no start-up banner, no line per kernel module loaded.

    Call before Warp starts (its banner is printed then).
    """
    import logging

    wp.config.log_level = logging.WARNING
    _init_without_driver_warning()


@contextlib.contextmanager
def compile_notice(after_s: float = 15.0):
    """Inside the block (building an environment), say on stderr once ``after_s`` seconds have
    passed that the Warp kernels are being compiled, since Warp's own lines are hidden; a block
    that took longer always ends with the notice said and how long it took."""
    import sys
    import threading
    import time

    start = time.monotonic()
    lock, said = threading.Lock(), []

    def notice():
        with lock:
            if not said:
                said.append(True)
                print(f"still starting after {after_s:.0f} s: the first run of this code on a machine compiles its Warp "
                      "kernels (1-3 min on a CPU, about 2.5 min on a GPU; later runs load them from Warp's kernel "
                      "cache, and slr-precompile fills it beforehand)...", file=sys.stderr, flush=True)

    timer = threading.Timer(after_s, notice)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        if time.monotonic() - start > after_s:
            notice()  # if the timer's thread did not get to it
            print(f"started in {time.monotonic() - start:.0f} s", file=sys.stderr, flush=True)


NO_DRIVER_WARNING = "Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"
"""What Warp's native library prints on every start on a machine without a GPU (where
:func:`resolve_device` explains a ``--device cuda`` itself)."""


def _init_without_driver_warning() -> None:
    """Start Warp with its native stderr passed on, less the no-driver line."""
    import os
    import sys
    import tempfile

    context = getattr(getattr(wp, "_src", None), "context", None)
    if context is None or getattr(context, "runtime", None) is not None:  # unknown layout, or started
        return
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as caught:
        os.dup2(caught.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            caught.seek(0)
            text = caught.read().decode(errors="replace")
    kept = [line for line in text.splitlines(keepends=True) if not line.startswith(NO_DRIVER_WARNING)]
    sys.stderr.write("".join(kept))


_WARP_STREAMS: dict = {}
"""device -> Warp's own stream, kept when another stream is made current."""
_NON_BLOCKING: dict = {}
"""device -> the non-blocking torch stream shared with Warp (one per device and process)."""


def share_stream_with_torch(device: str, kind: str = "blocking") -> None:
    """Make Warp and torch use one stream on ``device``, so that Warp kernels, the captured step
    graph and torch ops run in order, with no synchronisation at the boundary (and no host sync).

    ``kind`` "blocking": Warp's own stream (created blocking: it waits for work on the legacy
    default stream, and such work waits for it). "non_blocking": a stream that torch creates,
    which has no such implicit ordering, so work that some library puts on the legacy default
    stream can neither wait for it nor break a CUDA graph capture on it. Neither is the legacy
    default stream, so graphs can be captured on both. Switching waits for the work queued on the
    previous stream. No-op on CPU.
    """
    if kind not in CUDA_STREAMS:
        raise ValueError(f"unknown CUDA stream kind {kind!r}: use one of {', '.join(CUDA_STREAMS)}")
    if not device.startswith("cuda"):
        return
    import torch

    warp_own = _WARP_STREAMS.setdefault(device, wp.get_stream(device))
    if kind == "blocking":
        stream = warp_own
    else:
        if device not in _NON_BLOCKING:
            _NON_BLOCKING[device] = wp.stream_from_torch(torch.cuda.Stream(device=device))
        stream = _NON_BLOCKING[device]
    if wp.get_stream(device) is not stream:
        wp.synchronize_device(device)
        wp.set_stream(stream, device=device)
    torch.cuda.set_stream(wp.stream_to_torch(stream))

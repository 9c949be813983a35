"""Capture a torch function as a CUDA graph on the current (the env's, Warp's) stream."""

from __future__ import annotations

import gc
from collections.abc import Callable

import torch


def capture(fn: Callable[[], object], device: torch.device, what: str, switch: str,
            mode: str = "thread_local", side_stream: bool = False) -> tuple[torch.cuda.CUDAGraph, object]:
    """Record ``fn()`` into a new graph; returns (graph, fn's outputs, static for every replay).

    Capturing does not run ``fn``: replay the graph to run it. The current stream is used, so
    the graph is ordered with the env's Warp work. Garbage collection is off meanwhile (a
    finaliser freeing a Warp array or graph mid-capture would invalidate it), and the capture
    ``mode`` is thread_local by default (CUDA calls of other threads, loggers, do not invalidate
    it; "relaxed" also allows this thread's calls that are unsafe during a capture). A failed
    capture raises, naming ``what`` was captured and the config ``switch`` that turns it off:
    it can leave torch's CUDA generator unusable, so there is no silent eager fallback.
    ``side_stream`` records on torch's own capture stream instead (after a device sync); the
    replay still runs on the stream current at replay time.
    """
    stream = None if side_stream else torch.cuda.current_stream(device)
    torch.cuda.synchronize(device)
    graph = torch.cuda.CUDAGraph()
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        with torch.cuda.graph(graph, stream=stream, capture_error_mode=mode):
            out = fn()
    except RuntimeError as exc:
        raise RuntimeError(f"capturing {what} as a CUDA graph failed ({exc}); set {switch} = False to run it eagerly") from exc
    finally:
        if gc_was_enabled:
            gc.enable()
    return graph, out

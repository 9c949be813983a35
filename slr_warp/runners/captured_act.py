"""The rollout's policy step (extras read + ``policy.act``) replayed as one CUDA graph.

The env's observation, history and extras are views of Warp arrays at fixed addresses, and the
policy's parameters are updated in place, so one capture stays valid for the whole run: each
replay reads the current observations and weights and draws fresh action noise (PyTorch advances
the CUDA generator's offset per replay). On CPU, or where capture fails, the step runs eagerly.
"""

from __future__ import annotations

import warnings
from typing import Callable

import torch


class CapturedAct:
    """Call ``fn()`` (returning a tuple of tensors / dataclasses of tensors) through a CUDA graph.

    ``captured`` tells whether the graph is in use. The returned objects are the graph's static
    outputs, overwritten by the next call: copy what must be kept (the rollout storage does).
    """

    def __init__(self, fn: Callable[[], object], device: torch.device, enabled: bool = True, warm_up: int = 3):
        self.fn = fn
        self.graph = None
        self.out = None
        if not enabled or device.type != "cuda":
            return
        try:
            stream = torch.cuda.current_stream(device)  # the env's (Warp's) stream: same ordering
            for _ in range(warm_up):  # lazy initialisation (cuBLAS workspaces) must happen outside capture
                fn()
            torch.cuda.synchronize(device)
            graph = torch.cuda.CUDAGraph()
            with torch.cuda.graph(graph, stream=stream):
                out = fn()
            self.graph, self.out = graph, out
        except RuntimeError as exc:  # keep training: eager inference is only slower
            warnings.warn(f"policy inference runs eagerly: CUDA graph capture failed ({exc})", stacklevel=2)
            torch.cuda.synchronize(device)

    @property
    def captured(self) -> bool:
        return self.graph is not None

    def __call__(self):
        if self.graph is None:
            return self.fn()
        self.graph.replay()
        return self.out

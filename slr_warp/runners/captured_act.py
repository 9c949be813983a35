"""The rollout's policy step (extras read + ``policy.act``) replayed as one CUDA graph.

The env's observation, history and extras are views of Warp arrays at fixed addresses, and the
policy's parameters are updated in place, so one capture stays valid for the whole run: each
replay reads the current observations and weights and draws fresh action noise (PyTorch advances
the CUDA generator's offset per replay). On CPU the step runs eagerly. A failed capture raises: it
can leave torch's CUDA generator unusable, so there is no silent eager fallback.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from slr_warp.cuda_graph import capture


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
        for _ in range(warm_up):  # lazy initialisation (cuBLAS workspaces) must happen outside capture
            fn()
        self.graph, self.out = capture(fn, device, "the rollout's policy step", "runner.capture_policy")

    @property
    def captured(self) -> bool:
        return self.graph is not None

    def __call__(self):
        if self.graph is None:
            return self.fn()
        self.graph.replay()
        return self.out

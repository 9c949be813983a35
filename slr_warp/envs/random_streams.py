"""The step counter that keys every random draw of Go2Env (``kernels/random_streams``)."""

from __future__ import annotations

import warp as wp

from slr_warp.envs.feature import Feature
from slr_warp.kernels import random_streams as rs_k


class StepCounter(Feature):
    """``step_counter`` (1,) int: policy steps and resets so far, on the device, so that a captured
    step draws new random numbers at every replay."""

    def __init__(self, device: str):
        self.device = device
        self.step_counter = wp.zeros(1, dtype=int, device=device)

    def advance(self) -> None:
        """One more (captured in the step graph)."""
        wp.launch(rs_k.advance_counter_kernel, dim=1, outputs=[self.step_counter], device=self.device)

    def restart(self) -> None:
        self.step_counter.zero_()

    def carried_arrays(self) -> dict[str, wp.array]:
        return {"step_counter": self.step_counter}

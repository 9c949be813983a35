"""What the env asks of each of its features (``Go2Env.features``)."""

from __future__ import annotations

import torch
import warp as wp


class Feature:
    """A part of the env that owns buffers.

    A feature allocates its buffers once, launches only its own kernels (``kernels/<feature>.py``)
    and writes only its own buffers; the env hands it the arrays it reads and asks it to act. The
    env loops over its features for what every one of them may be asked (each a no-op unless the
    feature has something to do).
    """

    def carried_arrays(self) -> dict[str, wp.array]:
        """The arrays whose values carry from one step to the next, by the names the saved env
        state keeps them under."""
        return {}

    def restart(self) -> None:
        """Back to the values before the first step (after the env's warm-up step). Buffers that a
        reset of every world rewrites need nothing here."""

    def upgrade_state(self, state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """A saved state, from before this feature's arrays changed shape, brought to their shapes
        (before it is copied into them); as it is by default."""
        return state

    def after_load(self) -> None:
        """Bring what depends on the carried arrays in line with them, after a saved state was
        copied into them."""

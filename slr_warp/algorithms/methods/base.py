"""Latent blocks: pieces of the actor's input beyond o_t, one per representation method.

A method's policy (:class:`~slr_warp.algorithms.methods.policy.LatentActorCritic`) feeds
the actor [o_t, block_1, block_2, ...]. Each block is a :class:`LatentBlock` with two paths:

* training (rollouts and the PPO update): ``features(history, privileged)`` returns the
  actor's and the critic's copy of the block (each (B, F)); here a block decides where
  gradient flows (a detached copy for the actor keeps PPO's gradient out of an estimator)
  and may read privileged quantities (the implicit teacher reads e_t);
* deployment: ``inference_features(history)`` (B, F) from the observation history alone,
  computed by ``inference_head()``, a module on the flattened history (B, H*O) that export
  copies into the deployed policy.

``extra_fields`` names the rollout extras (see :mod:`.extras`) the block or its loss reads.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import Tensor, nn

from slr_warp.algorithms.networks import flatten_history

Privileged = Mapping[str, Tensor] | None


class LatentBlock(nn.Module):
    """Base class of a block of the actor's input inferred from o^H (see the module docstring)."""

    feature_dim: int
    """F, the block's width in the actor's input."""
    extra_fields: dict[str, tuple[int, ...]]
    """Rollout extras (name -> per-env shape) the block or its loss reads; set in ``__init__``."""

    def features(self, history: Tensor, privileged: Privileged) -> tuple[Tensor, Tensor]:
        """(actor block, critic block), each (B, F), for training."""
        raise NotImplementedError

    def inference_head(self) -> nn.Module:
        """Module mapping the flat history (B, H*O) to the deployed block (B, F)."""
        raise NotImplementedError

    def finish(self) -> None:
        """Build what the block builds after the policy's actor and critic (nothing by default)."""

    def inference_features(self, history: Tensor) -> Tensor:
        """Deployed block (B, F) from o^H (B, H, O) only."""
        return self.inference_head()(flatten_history(history))


class ConcatEncoder(nn.Module):
    """Concatenation of inference heads: flat history (B, H*O) -> (B, sum F)."""

    def __init__(self, heads: Sequence[nn.Module]) -> None:
        super().__init__()
        self.heads = nn.ModuleList(heads)

    def forward(self, flat_history: Tensor) -> Tensor:
        return torch.cat([head(flat_history) for head in self.heads], dim=-1)

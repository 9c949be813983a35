"""SLR's self-learned latent as a block of a combined method (SLR w/ explicit, SLR w/ implicit).

Same networks and gradient routing as :class:`~slr_warp.algorithms.networks.SLRActorCritic`:
z_t = phi(o^H_t) (B, Z); the actor reads sg(z_t), the critic z_t (its gradient reaches phi);
the transition model mu([z_t, a_t]) -> z~_{t+1} serves the triplet loss
(:class:`~slr_warp.algorithms.slr.SLRLoss` with ``model=`` this block).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from slr_warp.algorithms.config import NetworkConfig
from slr_warp.algorithms.methods.base import LatentBlock, Privileged, flatten_history
from slr_warp.algorithms.networks import mlp


class SelfLearnedLatent(LatentBlock):
    """Encoder phi (H*O -> Z) and transition model mu (Z + A -> Z) of SLR."""

    def __init__(
        self, obs_dim: int, action_dim: int, history_length: int, network: NetworkConfig
    ) -> None:
        super().__init__()
        act, z = network.activation, network.latent_dim
        self.feature_dim = z
        self.extra_fields = {}
        self.encoder = mlp(history_length * obs_dim, network.encoder_hidden_dims, z, act)
        self.transition = mlp(z + action_dim, network.transition_hidden_dims, z, act)

    def encode(self, history: Tensor) -> Tensor:
        """z = phi(o^H): (B, H, O) or (B, H*O) -> (B, Z)."""
        return self.encoder(flatten_history(history))

    def predict_next_latent(self, latent: Tensor, actions: Tensor) -> Tensor:
        """z~_{t+1} = mu([z_t, a_t]): (B, Z), (B, A) -> (B, Z)."""
        return self.transition(torch.cat((latent, actions), dim=-1))

    def features(self, history: Tensor, privileged: Privileged) -> tuple[Tensor, Tensor]:
        latent = self.encode(history)
        return latent.detach(), latent

    def inference_head(self) -> nn.Module:
        return self.encoder

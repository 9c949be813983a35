"""SLR's self-learned latent: the block of the SLR policy and of SLR w/ explicit / w/ implicit.

z_t = phi(o^H_t) (B, Z), no output activation; the actor reads sg(z_t), the critic z_t (its
gradient reaches phi); the transition model mu([z_t, a_t]) -> z~_{t+1} (B, Z) serves only the
triplet loss (:class:`~slr_warp.algorithms.slr.SLRLoss` with ``model=`` this block).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from slr_warp.algorithms.config import NetworkConfig
from slr_warp.algorithms.methods.base import LatentBlock, Privileged
from slr_warp.algorithms.networks import flatten_history, mlp

LEGACY_PREFIXES = {"encoder.": "blocks.slr.encoder.", "transition.": "blocks.slr.transition."}
"""Parameter names of SLR policies saved before SLR became a latent block -> today's."""


class SelfLearnedLatent(LatentBlock):
    """Encoder phi (H*O -> Z) and transition model mu (Z + A -> Z) of SLR.

    The transition model is built in :meth:`finish`, after the policy's actor and critic, so
    that the deployed networks draw their initial weights first (encoder, actor, critic, then
    the transition model), as the SLR policy always has.
    """

    def __init__(
        self, obs_dim: int, action_dim: int, history_length: int, network: NetworkConfig
    ) -> None:
        super().__init__()
        self.feature_dim = network.latent_dim
        self.extra_fields = {}
        self._network, self._action_dim = network, action_dim
        self.encoder = mlp(history_length * obs_dim, network.encoder_hidden_dims, network.latent_dim,
                           network.activation)
        self.transition: nn.Module | None = None

    def finish(self) -> None:
        z = self._network.latent_dim
        self.transition = mlp(z + self._action_dim, self._network.transition_hidden_dims, z, self._network.activation)

    def encode(self, history: Tensor) -> Tensor:
        """z = phi(o^H): history (B, H, O) or already flat (B, H*O) -> (B, Z)."""
        return self.encoder(flatten_history(history))

    def predict_next_latent(self, latent: Tensor, actions: Tensor) -> Tensor:
        """z~_{t+1} = mu([z_t, a_t]): latent (B, Z), actions (B, A) -> (B, Z)."""
        return self.transition(torch.cat((latent, actions), dim=-1))

    def features(self, history: Tensor, privileged: Privileged) -> tuple[Tensor, Tensor]:
        latent = self.encode(history)
        return latent.detach(), latent

    def inference_head(self) -> nn.Module:
        return self.encoder

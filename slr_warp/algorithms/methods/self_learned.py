"""SLR's self-learned latent as a block of a combined method (SLR w/ explicit, SLR w/ implicit).

Same networks, latent maths (:class:`~slr_warp.algorithms.networks.SLRLatent`) and gradient routing
as :class:`~slr_warp.algorithms.networks.SLRActorCritic`, which stays a class of its own so that
plain SLR keeps its parameter names (``encoder.*``, ``transition.*``) and initial weights:
z_t = phi(o^H_t) (B, Z); the actor reads sg(z_t), the critic z_t (its gradient reaches phi);
the transition model mu([z_t, a_t]) -> z~_{t+1} serves the triplet loss
(:class:`~slr_warp.algorithms.slr.SLRLoss` with ``model=`` this block).
"""

from __future__ import annotations

from torch import Tensor, nn

from slr_warp.algorithms.config import NetworkConfig
from slr_warp.algorithms.methods.base import LatentBlock, Privileged
from slr_warp.algorithms.networks import SLRLatent, mlp


class SelfLearnedLatent(SLRLatent, LatentBlock):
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

    def features(self, history: Tensor, privileged: Privileged) -> tuple[Tensor, Tensor]:
        latent = self.encode(history)
        return latent.detach(), latent

    def inference_head(self) -> nn.Module:
        return self.encoder

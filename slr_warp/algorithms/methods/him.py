"""Hybrid Internal Model (HIM): explicit velocity plus a contrastively learned latent.

Networks (``HIMConfig``; ``B`` batch, ``Z`` latent size, ``K`` prototypes):

* history encoder: o^H (B, H*O) -> [v~_t (3), z_t (Z)], z_t L2-normalised;
* target encoder: o_{t+1} (B, O) -> z+_{t+1} (Z), L2-normalised (the successor state's
  response the internal model should anticipate);
* prototypes C (K, Z), L2-normalised when used.

Losses:

    L_vel  = velocity_coef * mean (v~_t - v_t)^2                          (v_t: base velocity)
    L_swap = swap_coef * mean_i -1/2 [q+_i . log p_i + q_i . log p+_i]

with scores s_i = z_i C^T, s+_i = z+_i C^T (B, K), p = softmax(s / temperature), codes
q = SinkhornKnopp(s), q+ = SinkhornKnopp(s+) (no gradient): each sample's code is predicted
from the other view (SwAV's swapped prediction). Samples whose o_{t+1} starts a new episode
are left out of the codes and the loss. The actor reads [o_t, sg(v~_t), sg(z_t)]; the critic
is privileged (set by the method: [o_t, v_t, e_t], optionally the height scan).

Differences from the authors' release, by choice: the history is the env's (10 steps, not
6); the velocity target is v_t of the state acted in (the release regresses the next
state's velocity); the swap loss sums over prototypes (the release averages over them).
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from slr_warp.algorithms.config import HIMConfig
from slr_warp.algorithms.methods import extras as ex
from slr_warp.algorithms.methods.base import LatentBlock, Privileged
from slr_warp.algorithms.networks import flatten_history, mlp
from slr_warp.algorithms.slr import masked_mean
from slr_warp.algorithms.storage import Batch

_TINY = 1e-12


@torch.no_grad()
def sinkhorn_knopp(
    scores: Tensor, epsilon: float, iterations: int, weights: Tensor | None = None
) -> Tensor:
    """Equipartitioned soft assignments of samples to prototypes.

    Args:
        scores: (B, K) similarities of B samples to K prototypes.
        epsilon: entropy regularisation (smaller: harder codes).
        iterations: alternating normalisations (prototypes, then samples).
        weights: (B,) 0/1; samples with weight 0 get an all-zero code and take no mass.

    Returns:
        (B, K) codes: each kept sample's row sums to 1 and, after enough iterations, every
        prototype receives (number of kept samples) / K in total.
    """
    batch, prototypes = scores.shape
    w = torch.ones(batch, device=scores.device, dtype=scores.dtype) if weights is None else weights
    q = torch.exp((scores - scores.max()) / epsilon).T * w  # (K, B)
    kept = w.sum().clamp(min=1.0)
    q = q / q.sum().clamp(min=_TINY)
    for _ in range(iterations):
        q = q / q.sum(dim=1, keepdim=True).clamp(min=_TINY) / prototypes
        q = q / q.sum(dim=0, keepdim=True).clamp(min=_TINY) / kept
    return (q * kept).T


def swapped_prediction_loss(
    scores: Tensor, target_scores: Tensor, cfg: HIMConfig, weights: Tensor | None = None
) -> Tensor:
    """Per-sample swapped-prediction cross-entropy (B,) of two views' scores (B, K)."""
    codes = sinkhorn_knopp(scores, cfg.sinkhorn_epsilon, cfg.sinkhorn_iterations, weights)
    target_codes = sinkhorn_knopp(
        target_scores, cfg.sinkhorn_epsilon, cfg.sinkhorn_iterations, weights
    )
    log_p = F.log_softmax(scores / cfg.temperature, dim=-1)
    log_p_target = F.log_softmax(target_scores / cfg.temperature, dim=-1)
    return -0.5 * ((target_codes * log_p).sum(-1) + (codes * log_p_target).sum(-1))


class HIMEncoder(nn.Module):
    """Flat history (B, H*O) -> [v~ (3), z / ||z|| (Z)] (B, 3 + Z)."""

    def __init__(self, input_dim: int, hidden_dims: tuple[int, ...], latent_dim: int, activation: str):
        super().__init__()
        self.net = mlp(input_dim, hidden_dims, ex.BASE_LIN_VEL_DIM + latent_dim, activation)

    def forward(self, flat_history: Tensor) -> Tensor:
        out = self.net(flat_history)
        v = out[:, : ex.BASE_LIN_VEL_DIM]
        z = F.normalize(out[:, ex.BASE_LIN_VEL_DIM :], dim=-1)
        return torch.cat((v, z), dim=-1)


class HybridInternalModel(LatentBlock):
    """HIM's estimator as a latent block: history encoder, target encoder and prototypes."""

    def __init__(self, obs_dim: int, history_length: int, cfg: HIMConfig, activation: str = "elu"):
        super().__init__()
        self.feature_dim = ex.BASE_LIN_VEL_DIM + cfg.latent_dim
        self.extra_fields = {ex.BASE_LIN_VEL: (ex.BASE_LIN_VEL_DIM,)}
        self.encoder = HIMEncoder(
            history_length * obs_dim, cfg.encoder_hidden_dims, cfg.latent_dim, activation
        )
        self.target = mlp(obs_dim, cfg.target_hidden_dims, cfg.latent_dim, activation)
        self.prototypes = nn.Parameter(torch.randn(cfg.num_prototypes, cfg.latent_dim))

    def estimate(self, history: Tensor) -> tuple[Tensor, Tensor]:
        """(v~ (B, 3), unit z (B, Z)) from o^H (B, H, O)."""
        out = self.encoder(flatten_history(history))
        return out[:, : ex.BASE_LIN_VEL_DIM], out[:, ex.BASE_LIN_VEL_DIM :]

    def target_latent(self, next_obs: Tensor) -> Tensor:
        """Unit z+_{t+1} (B, Z) of o_{t+1} (B, O)."""
        return F.normalize(self.target(next_obs), dim=-1)

    def features(self, history: Tensor, privileged: Privileged) -> tuple[Tensor, Tensor]:
        out = self.encoder(flatten_history(history)).detach()
        return out, out

    def inference_head(self) -> nn.Module:
        return self.encoder


class HIMLoss:
    """Velocity regression and swapped-prototype loss of a :class:`HybridInternalModel`.

    Log keys: ``velocity``, ``swap`` (unweighted), ``valid_fraction``. ``param_group`` gives
    the estimator its own Adam group (HIM trains it with a separate optimiser).
    """

    def __init__(self, cfg: HIMConfig, model: HybridInternalModel) -> None:
        self.cfg = cfg
        self.model = model

    def loss(self, batch: Batch, policy: nn.Module) -> tuple[Tensor, dict[str, Tensor]]:
        if batch.history is None or batch.next_history is None:
            raise ValueError("HIM needs history and next_history in the rollout storage")
        cfg = self.cfg
        velocity, latent = self.model.estimate(batch.history)
        target_velocity = ex.require(batch.extras, ex.BASE_LIN_VEL, "HIM's velocity loss")
        velocity_loss = (velocity - target_velocity).square().mean()
        next_latent = self.model.target_latent(batch.next_history[:, -1])
        prototypes = F.normalize(self.model.prototypes, dim=-1)
        valid = 1.0 - batch.dones
        swap = swapped_prediction_loss(
            latent @ prototypes.T, next_latent @ prototypes.T, cfg, valid
        )
        swap_loss = masked_mean(swap, valid)
        total = cfg.velocity_coef * velocity_loss + cfg.swap_coef * swap_loss
        logs = {
            "velocity": velocity_loss.detach(),
            "swap": swap_loss.detach(),
            "valid_fraction": valid.mean(),
        }
        return total, logs

    def param_group(self) -> dict[str, Any] | None:
        if self.cfg.learning_rate is None:
            return None
        return {
            "params": list(self.model.parameters()),
            "lr": self.cfg.learning_rate,
            "max_grad_norm": self.cfg.max_grad_norm,
        }

    def state_dict(self) -> dict[str, Any]:
        return {"num_prototypes": self.cfg.num_prototypes, "temperature": self.cfg.temperature}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Nothing to restore: the networks and prototypes are part of the policy."""

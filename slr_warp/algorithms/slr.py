"""SLR's triplet loss (paper Eq. 5) as a PPO extension.

For each sample i of a minibatch (``B`` samples, latent size ``Z``):

* z_t     = phi(o^H_t)                (encoder on the stored history),
* z~_{t+1} = mu(z_t, a_t)             (transition model),
* z_{t+1} = phi(o^H_{t+1})            (encoder on the stored next history: anchor),
* z_{t+n} = z_{t+1} of another sample j != i of the same minibatch (negative).

Paper:    L_i = max(||z_{t+1} - z~_{t+1}||^2 - ||z_{t+1} - z_{t+n}||^2 + m, 0)
Released: L_i = ||z_{t+1} - z~_{t+1}||^2 + max(0, m - ||z_{t+1} - z_{t+n}||^2)

Choices made here:

* **Negatives** are the anchors of other samples: j = (i + k_i) mod B with k_i drawn
  uniformly from {1, ..., B-1}, so j is uniform over the other samples and never i. The
  negative is therefore never sample i's own positive z_{t+1}; it is another transition's
  next latent, i.e. a latent of a different time and/or environment (the paper's
  "RandomSample(D)", n != 1). Using next latents also reuses the anchor forward pass.
* **Resets**: ``done_t = 1`` means o^H_{t+1} already belongs to a new episode, so the pair
  (z_t, z_{t+1}) is not a transition; such samples are masked out and the loss is the mean
  over the remaining ones (0 if none remain). Their latents may still serve as negatives
  of other samples: they are genuine states.
* **Gradients**: the loss reaches mu and phi through z_t and z~_{t+1}, and phi through the
  anchor z_{t+1} (the paper updates pi, mu, phi with L_ppo + alpha L_trip). The negative
  is detached by default, as in the released code (``SLRConfig.detach_negative``), so each
  sample pushes only its own anchor away. The actor receives no gradient from this loss
  (it is only coupled to it by the shared optimiser step).
"""

from __future__ import annotations

import warnings
from typing import Any

import torch
from torch import Tensor, nn

from slr_warp.algorithms.config import SLRConfig
from slr_warp.algorithms.storage import Batch


def squared_distance(a: Tensor, b: Tensor) -> Tensor:
    """||a - b||^2 along the last dim: (B, Z), (B, Z) -> (B,)."""
    return (a - b).square().sum(dim=-1)


def triplet_loss_paper(
    anchor: Tensor, prediction: Tensor, negative: Tensor, margin: float
) -> Tensor:
    """Per-sample Eq. 5: max(||anchor - prediction||^2 - ||anchor - negative||^2 + m, 0) (B,)."""
    return torch.relu(
        squared_distance(anchor, prediction) - squared_distance(anchor, negative) + margin
    )


def triplet_loss_released(
    anchor: Tensor, prediction: Tensor, negative: Tensor, margin: float
) -> Tensor:
    """Per-sample released variant (B,):
    ||anchor - prediction||^2 + max(0, m - ||anchor - negative||^2)."""
    return squared_distance(anchor, prediction) + torch.relu(
        margin - squared_distance(anchor, negative)
    )


_TRIPLET_LOSSES = {"paper": triplet_loss_paper, "released": triplet_loss_released}


def masked_mean(values: Tensor, mask: Tensor) -> Tensor:
    """Mean of ``values`` (B,) over entries with ``mask`` (B,) = 1; 0 when the mask is empty."""
    mask = mask.to(values.dtype)
    return (values * mask).sum() / mask.sum().clamp(min=1.0)


def sample_negative_indices(
    batch_size: int, device: torch.device | str = "cpu", generator: torch.Generator | None = None
) -> Tensor:
    """For each i in [0, B) an index j != i, uniform over the other B-1 samples: (B,) int64."""
    if batch_size < 2:
        raise ValueError("negative sampling needs at least two samples")
    offsets = torch.randint(1, batch_size, (batch_size,), device=device, generator=generator)
    return (torch.arange(batch_size, device=device) + offsets) % batch_size


class SLRLoss:
    """Triplet-loss extension for :class:`~slr_warp.algorithms.ppo.PPO`.

    ``model`` (default: the ``"slr"`` block of the policy passed to :meth:`loss`) must provide
    ``encode(history) -> (B, Z)`` and ``predict_next_latent(latent, actions) -> (B, Z)``
    (SLR's latent block, :class:`~slr_warp.algorithms.methods.self_learned.SelfLearnedLatent`,
    of the SLR policy or of a combined method); the batch
    must carry ``history`` and ``next_history``. The networks live in the policy, so this
    object owns no parameters and its state is only its configuration.
    """

    def __init__(
        self,
        cfg: SLRConfig | None = None,
        generator: torch.Generator | None = None,
        model: nn.Module | None = None,
    ) -> None:
        self.cfg = cfg or SLRConfig()
        self.generator = generator
        self.model = model
        self._triplet = _TRIPLET_LOSSES[self.cfg.variant]

    def loss(self, batch: Batch, policy: nn.Module) -> tuple[Tensor, dict[str, Tensor]]:
        """coef * masked mean triplet loss, and logs (unweighted loss, distances, valid share)."""
        if batch.history is None or batch.next_history is None:
            raise ValueError("the SLR loss needs history and next_history in the rollout storage")
        cfg = self.cfg
        model = self.model if self.model is not None else policy.blocks["slr"]
        # one encoder pass over o^H_t and o^H_{t+1} together: half the kernel launches of two passes
        latent, next_latent = model.encode(torch.cat((batch.history, batch.next_history))).chunk(2)
        prediction = model.predict_next_latent(latent, batch.actions)
        negative_index = sample_negative_indices(
            next_latent.shape[0], next_latent.device, self.generator
        )
        negative = next_latent[negative_index]
        if cfg.detach_negative:
            negative = negative.detach()
        anchor = next_latent.detach() if cfg.detach_next_latent else next_latent
        valid = 1.0 - batch.dones
        triplet = masked_mean(self._triplet(anchor, prediction, negative, cfg.margin), valid)
        with torch.no_grad():
            logs = {
                "triplet": triplet.detach(),
                "positive_distance": masked_mean(squared_distance(anchor, prediction), valid),
                "negative_distance": masked_mean(squared_distance(anchor, negative), valid),
                "valid_fraction": valid.mean(),
            }
        return cfg.coef * triplet, logs

    def state_dict(self) -> dict[str, Any]:
        return {"variant": self.cfg.variant, "coef": self.cfg.coef, "margin": self.cfg.margin}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Nothing to restore; a differing saved configuration is reported."""
        saved = (state.get("variant"), state.get("coef"), state.get("margin"))
        if saved != (self.cfg.variant, self.cfg.coef, self.cfg.margin) and any(
            s is not None for s in saved
        ):
            warnings.warn(
                f"checkpoint's triplet loss {saved} differs from the configured one", stacklevel=2
            )

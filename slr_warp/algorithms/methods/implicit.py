"""Implicit privileged latent, trained in one stage with a regularised student (ROA-style).

* teacher (RMA's environment-factor encoder): l_t = mu(e_t) (B, L), e_t the 10 privileged
  values; in training the actor reads [o_t, l_t] and the critic [o_t, l_t], both without
  a stop-gradient, so PPO trains mu end to end;
* student (adaptation module): l^_t = phi(o^H_t) (B, L) from proprioception only.

Losses (``ImplicitConfig``), over samples whose e_t describes the current state:

    L_student = student_coef        * mean ||l^_t - sg(l_t)||^2   (trains phi only)
    L_reg     = regularization_coef * mean ||l_t - sg(l^_t)||^2   (pulls mu towards phi)

Choice of input: rollouts and the PPO update always use the teacher latent l_t (no switching
or mixing), the deployed policy (``act_inference``, export) uses l^_t in its place. The
regulariser keeps l_t within reach of what o^H can tell, which is what makes that swap work
without a second training stage.
"""

from __future__ import annotations

from typing import Any

from torch import Tensor, nn

from slr_warp.algorithms.config import ImplicitConfig
from slr_warp.algorithms.methods import extras as ex
from slr_warp.algorithms.methods.base import LatentBlock, Privileged
from slr_warp.algorithms.networks import flatten_history, mlp
from slr_warp.algorithms.slr import masked_mean, squared_distance
from slr_warp.algorithms.storage import Batch


class PrivilegedLatent(LatentBlock):
    """Teacher mu (e_t -> L) for training and student phi (H*O -> L) for deployment."""

    def __init__(
        self,
        obs_dim: int,
        history_length: int,
        cfg: ImplicitConfig,
        privileged_dim: int,
        activation: str = "elu",
    ) -> None:
        super().__init__()
        self.feature_dim = cfg.latent_dim
        self.privileged_dim = privileged_dim
        self.extra_fields = {ex.PRIVILEGED: (privileged_dim,)}
        latent = cfg.latent_dim
        self.teacher = mlp(privileged_dim, cfg.teacher_hidden_dims, latent, activation)
        self.student = mlp(history_length * obs_dim, cfg.student_hidden_dims, latent, activation)

    def teacher_latent(self, privileged: Privileged) -> Tensor:
        """l_t = mu(e_t): e_t (B, 10) from the rollout extras -> (B, L)."""
        e = ex.require(privileged, ex.PRIVILEGED, "the implicit teacher encoder")
        return self.teacher(e.reshape(-1, self.privileged_dim))

    def student_latent(self, history: Tensor) -> Tensor:
        """l^_t = phi(o^H): (B, H, O) -> (B, L)."""
        return self.student(flatten_history(history))

    def features(self, history: Tensor, privileged: Privileged) -> tuple[Tensor, Tensor]:
        latent = self.teacher_latent(privileged)
        return latent, latent

    def inference_head(self) -> nn.Module:
        return self.student


class ImplicitLatentLoss:
    """Student and regulariser losses of a :class:`PrivilegedLatent` (PPO extension).

    Log keys: ``student`` and ``regularization`` (unweighted), ``valid_fraction``.
    """

    def __init__(self, cfg: ImplicitConfig, block: PrivilegedLatent) -> None:
        self.cfg = cfg
        self.block = block

    def loss(self, batch: Batch, policy: nn.Module) -> tuple[Tensor, dict[str, Tensor]]:
        if batch.history is None:
            raise ValueError("the implicit student needs histories in the rollout storage")
        teacher = self.block.teacher_latent(batch.extras)
        student = self.block.student_latent(batch.history)
        valid = ex.valid_mask(batch.extras, teacher)
        student_loss = masked_mean(squared_distance(student, teacher.detach()), valid)
        regularization = masked_mean(squared_distance(teacher, student.detach()), valid)
        total = self.cfg.student_coef * student_loss + self.cfg.regularization_coef * regularization
        logs = {
            "student": student_loss.detach(),
            "regularization": regularization.detach(),
            "valid_fraction": valid.mean(),
        }
        return total, logs

    def state_dict(self) -> dict[str, Any]:
        return {
            "student_coef": self.cfg.student_coef,
            "regularization_coef": self.cfg.regularization_coef,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Nothing to restore: teacher and student are part of the policy."""

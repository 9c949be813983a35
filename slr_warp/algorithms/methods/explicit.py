"""Explicit estimation (concurrent state estimation): e~_t = phi(o^H_t) regresses measured quantities.

Targets (``ExplicitConfig.targets``, concatenated in order), in their physical units: by default
e_t alone (10 values: friction, restitution, 4 foot heights [m], 4 foot contacts), the paper's
explicit method (``--algo explicit``); ``explicit-velocity`` puts the base linear velocity (3,
body frame, m/s) before it (13 values). The policy reads [o_t, sg(e~_t)], the critic
[o_t, sg(e~_t)]: the estimator learns from its regression loss only

    L = coef * mean_i mean_k w_ik (e~_ik - y_ik)^2 / mean w,

where w_ik masks the e_t columns of samples whose e_t is stale (an env that cannot refresh e_t
right after a reset marks them, see :mod:`.extras`; Go2Env refreshes it, so its weights are all
ones); velocity columns, where estimated, are always used.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor, nn

from slr_warp.algorithms.config import ExplicitConfig
from slr_warp.algorithms.methods import extras as ex
from slr_warp.algorithms.methods.base import LatentBlock, Privileged
from slr_warp.algorithms.networks import flatten_history, mlp
from slr_warp.algorithms.storage import Batch


def target_sizes(cfg: ExplicitConfig, privileged_dim: int) -> dict[str, int]:
    """Target name -> number of values, in estimator-output order (e_t has ``privileged_dim``)."""
    sizes = {ex.BASE_LIN_VEL: ex.BASE_LIN_VEL_DIM, ex.PRIVILEGED: privileged_dim}
    return {name: sizes[name] for name in cfg.targets}


class ExplicitEstimator(LatentBlock):
    """phi: flat history (B, H*O) -> estimate (B, T) of the configured targets."""

    def __init__(
        self,
        obs_dim: int,
        history_length: int,
        cfg: ExplicitConfig,
        privileged_dim: int,
        activation: str = "elu",
    ) -> None:
        super().__init__()
        self.targets = target_sizes(cfg, privileged_dim)
        self.feature_dim = sum(self.targets.values())
        self.extra_fields = {name: (size,) for name, size in self.targets.items()}
        self.estimator = mlp(history_length * obs_dim, cfg.hidden_dims, self.feature_dim, activation)

    def estimate(self, history: Tensor) -> Tensor:
        """e~ = phi(o^H): (B, H, O) -> (B, T)."""
        return self.estimator(flatten_history(history))

    def features(self, history: Tensor, privileged: Privileged) -> tuple[Tensor, Tensor]:
        estimate = self.estimate(history).detach()
        return estimate, estimate

    def inference_head(self) -> nn.Module:
        return self.estimator

    def target(self, privileged: Privileged) -> tuple[Tensor, Tensor]:
        """(targets (B, T), column weights (B, T)) from the rollout extras."""
        values, weights = [], []
        for name, size in self.targets.items():
            value = ex.require(privileged, name, "the explicit estimator").reshape(-1, size)
            weight = torch.ones_like(value)
            if name == ex.PRIVILEGED:
                weight = weight * ex.valid_mask(privileged, value)[:, None]
            values.append(value)
            weights.append(weight)
        return torch.cat(values, dim=-1), torch.cat(weights, dim=-1)


class ExplicitEstimationLoss:
    """Supervised MSE of an :class:`ExplicitEstimator` (PPO extension, log keys ``mse`` and
    ``mse_<target>``); ``param_group`` gives the estimator its own Adam group when
    ``cfg.learning_rate`` is set."""

    def __init__(self, cfg: ExplicitConfig, estimator: ExplicitEstimator) -> None:
        self.cfg = cfg
        self.estimator = estimator

    def loss(self, batch: Batch, policy: nn.Module) -> tuple[Tensor, dict[str, Tensor]]:
        if batch.history is None:
            raise ValueError("the explicit estimator needs histories in the rollout storage")
        target, weight = self.estimator.target(batch.extras)
        error = (self.estimator.estimate(batch.history) - target).square()
        mse = (error * weight).sum() / weight.sum().clamp(min=1.0)
        logs: dict[str, Tensor] = {"mse": mse.detach()}
        with torch.no_grad():
            start = 0
            for name, size in self.estimator.targets.items():
                e, w = error[:, start : start + size], weight[:, start : start + size]
                logs[f"mse_{name}"] = (e * w).sum() / w.sum().clamp(min=1.0)
                start += size
        return self.cfg.coef * mse, logs

    def param_group(self) -> dict[str, Any] | None:
        if self.cfg.learning_rate is None:
            return None
        return {
            "params": list(self.estimator.parameters()),
            "lr": self.cfg.learning_rate,
            "max_grad_norm": self.cfg.max_grad_norm,
        }

    def state_dict(self) -> dict[str, Any]:
        return {"targets": list(self.cfg.targets), "coef": self.cfg.coef}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Nothing to restore: the estimator's weights are part of the policy."""

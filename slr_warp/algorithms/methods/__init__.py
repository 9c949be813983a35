"""The paper's comparison methods as latent blocks of one actor-critic, each with its losses.

See :mod:`slr_warp.algorithms.methods.spec` for the table of methods (policy inputs, critic
inputs, losses) and :mod:`slr_warp.algorithms.methods.extras` for the privileged quantities
recorded in the rollout.
"""

from slr_warp.algorithms.methods.base import ConcatEncoder, LatentBlock
from slr_warp.algorithms.methods.explicit import ExplicitEstimationLoss, ExplicitEstimator
from slr_warp.algorithms.methods.him import (
    HIMLoss,
    HybridInternalModel,
    sinkhorn_knopp,
    swapped_prediction_loss,
)
from slr_warp.algorithms.methods.implicit import ImplicitLatentLoss, PrivilegedLatent
from slr_warp.algorithms.methods.policy import LatentActorCritic
from slr_warp.algorithms.methods.self_learned import SelfLearnedLatent
from slr_warp.algorithms.methods.spec import BLOCKS, Method, MethodSpec, build_method

__all__ = [
    "BLOCKS",
    "ConcatEncoder",
    "ExplicitEstimationLoss",
    "ExplicitEstimator",
    "HIMLoss",
    "HybridInternalModel",
    "ImplicitLatentLoss",
    "LatentActorCritic",
    "LatentBlock",
    "Method",
    "MethodSpec",
    "PrivilegedLatent",
    "SelfLearnedLatent",
    "build_method",
    "sinkhorn_knopp",
    "swapped_prediction_loss",
]

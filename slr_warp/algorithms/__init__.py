"""PPO and the representation-learning modules that plug into it."""

from slr_warp.algorithms.config import (
    AlgorithmConfig,
    NetworkConfig,
    PPOConfig,
    SLRConfig,
    paper_network,
    paper_ppo,
    paper_slr,
    ppo_baseline,
    released_network,
    released_slr,
    slr_paper,
    slr_released,
)
from slr_warp.algorithms.factory import build_algorithm, build_storage
from slr_warp.algorithms.networks import (
    ActorCritic,
    PolicyEvaluation,
    PolicyStep,
    SLRActorCritic,
    mlp,
)
from slr_warp.algorithms.ppo import PPO, Extension, adaptive_learning_rate, gaussian_kl
from slr_warp.algorithms.slr import (
    SLRLoss,
    sample_negative_indices,
    triplet_loss_paper,
    triplet_loss_released,
)
from slr_warp.algorithms.storage import Batch, RolloutStorage

__all__ = [
    "AlgorithmConfig",
    "ActorCritic",
    "Batch",
    "Extension",
    "NetworkConfig",
    "PPO",
    "PPOConfig",
    "PolicyEvaluation",
    "PolicyStep",
    "RolloutStorage",
    "SLRActorCritic",
    "SLRConfig",
    "SLRLoss",
    "adaptive_learning_rate",
    "build_algorithm",
    "build_storage",
    "gaussian_kl",
    "mlp",
    "paper_network",
    "paper_ppo",
    "paper_slr",
    "ppo_baseline",
    "released_network",
    "released_slr",
    "sample_negative_indices",
    "slr_paper",
    "slr_released",
    "triplet_loss_paper",
    "triplet_loss_released",
]

"""Build the policy and its PPO for a method name ("slr" or "ppo")."""

from __future__ import annotations

import torch

from slr_warp.algorithms.config import AlgorithmConfig
from slr_warp.algorithms.networks import ActorCritic, SLRActorCritic
from slr_warp.algorithms.ppo import PPO, Extension
from slr_warp.algorithms.slr import SLRLoss
from slr_warp.algorithms.storage import RolloutStorage


def build_algorithm(
    cfg: AlgorithmConfig,
    obs_dim: int = 45,
    action_dim: int = 12,
    history_length: int = 10,
    device: torch.device | str = "cpu",
) -> PPO:
    """The method's policy on ``device`` wrapped in PPO with the method's extensions.

    ``"slr"``: :class:`SLRActorCritic` + the triplet loss under the extension name ``"slr"``;
    ``"ppo"``: :class:`ActorCritic` on o_t only, no extension.
    """
    extensions: dict[str, Extension] = {}
    if cfg.method == "slr":
        policy = SLRActorCritic(obs_dim, action_dim, history_length, cfg.network)
        extensions["slr"] = SLRLoss(cfg.slr)
    elif cfg.method == "ppo":
        policy = ActorCritic(obs_dim, action_dim, cfg.network)
    else:
        raise ValueError(f"unknown method {cfg.method!r}")
    return PPO(policy.to(device), cfg.ppo, extensions)


def build_storage(
    cfg: AlgorithmConfig,
    num_envs: int,
    obs_dim: int = 45,
    action_dim: int = 12,
    history_length: int = 10,
    device: torch.device | str = "cpu",
) -> RolloutStorage:
    """Rollout storage sized by ``cfg.ppo.num_steps_per_env``; keeps histories for SLR."""
    history_shape = (history_length, obs_dim) if cfg.method == "slr" else None
    return RolloutStorage(
        cfg.ppo.num_steps_per_env, num_envs, obs_dim, history_shape, action_dim, device
    )

"""Build any method from its config: policy, loss extensions and what the rollout must record.

| method | actor input (training / deployed) | critic input | losses besides PPO |
|---|---|---|---|
| ppo | o_t | o_t | - |
| slr | [o_t, sg(z)] | [o_t, z] | triplet |
| implicit | [o_t, l = mu(e_t)] / [o_t, phi(o^H)] | [o_t, l] | student, regulariser |
| explicit | [o_t, sg(e~)] | [o_t, sg(e~)] | estimation MSE |
| slr_explicit | [o_t, sg(z), sg(e~)] | [o_t, z, sg(e~)] | triplet, estimation MSE |
| slr_implicit | [o_t, sg(z), l] / [o_t, sg(z), phi(o^H)] | [o_t, z, l] | triplet, student, regulariser |
| him | [o_t, sg(v~), sg(z_him)] | [o_t, v, e_t (, height scan)] | velocity MSE, swap |

``ppo`` is :class:`~slr_warp.algorithms.networks.ActorCritic`; every other method, SLR included,
is a :class:`~slr_warp.algorithms.methods.policy.LatentActorCritic` over its latent blocks.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from torch import Tensor, nn

from slr_warp.algorithms.config import AlgorithmConfig
from slr_warp.algorithms.methods import extras as ex
from slr_warp.algorithms.methods.base import LatentBlock
from slr_warp.algorithms.methods.explicit import ExplicitEstimationLoss, ExplicitEstimator
from slr_warp.algorithms.methods.him import HIMLoss, HybridInternalModel
from slr_warp.algorithms.methods.implicit import ImplicitLatentLoss, PrivilegedLatent
from slr_warp.algorithms.methods.policy import LatentActorCritic
from slr_warp.algorithms.methods.self_learned import SelfLearnedLatent
from slr_warp.algorithms.networks import ActorCritic
from slr_warp.algorithms.ppo import Extension
from slr_warp.algorithms.shapes import EnvShapes
from slr_warp.algorithms.slr import SLRLoss

BLOCKS: dict[str, tuple[str, ...]] = {
    "slr": ("slr",),
    "implicit": ("implicit",),
    "explicit": ("explicit",),
    "slr_explicit": ("slr", "explicit"),
    "slr_implicit": ("slr", "implicit"),
    "him": ("him",),
}
"""Latent blocks of each composite method, in actor-input order."""


@dataclass(frozen=True)
class MethodSpec:
    """What the runner needs to know about a method besides its policy and losses.

    ``uses_history``: store o^H_t and o^H_{t+1} and pass o^H to the policy.
    ``extra_fields``: rollout extras (name -> per-env shape) recorded at every policy step.
    """

    name: str
    uses_history: bool
    extra_fields: Mapping[str, tuple[int, ...]] = field(default_factory=dict)

    def read_extras(self, env) -> dict[str, Tensor]:
        """The extras of the env's current state: name -> (N, ...)."""
        return ex.read_extras(env, self.extra_fields)

    def check_env(self, env) -> None:
        """Raise ValueError if ``env`` cannot provide the extras (e.g. no height scan)."""
        ex.check_extras(env, self.extra_fields)


@dataclass
class Method:
    """A built method: the policy, its PPO extensions and its :class:`MethodSpec`."""

    policy: nn.Module
    extensions: dict[str, Extension]
    spec: MethodSpec


def _block(name: str, cfg: AlgorithmConfig, shapes: EnvShapes) -> LatentBlock:
    act, obs_dim, history_length = cfg.network.activation, shapes.obs_dim, shapes.history_length
    if name == "slr":
        return SelfLearnedLatent(obs_dim, shapes.action_dim, history_length, cfg.network)
    if name == "explicit":
        return ExplicitEstimator(obs_dim, history_length, cfg.explicit, shapes.privileged_dim, act)
    if name == "implicit":
        return PrivilegedLatent(obs_dim, history_length, cfg.implicit, shapes.privileged_dim, act)
    if name == "him":
        return HybridInternalModel(obs_dim, history_length, cfg.him, act)
    raise ValueError(f"unknown latent block {name!r}")


def _extension(name: str, block: LatentBlock, cfg: AlgorithmConfig) -> Extension:
    if name == "slr":
        return SLRLoss(cfg.slr, model=block)
    if name == "explicit":
        return ExplicitEstimationLoss(cfg.explicit, block)
    if name == "implicit":
        return ImplicitLatentLoss(cfg.implicit, block)
    return HIMLoss(cfg.him, block)


def _privileged_critic(cfg: AlgorithmConfig, shapes: EnvShapes) -> dict[str, tuple[int, ...]]:
    """[base_lin_vel (3), e_t] and, with ``critic_height_scan``, the height scan."""
    fields = {ex.BASE_LIN_VEL: (ex.BASE_LIN_VEL_DIM,), ex.PRIVILEGED: (shapes.privileged_dim,)}
    if cfg.privileged.critic_height_scan:
        fields[ex.HEIGHT_SCAN] = (shapes.height_scan_dim,)
    return fields


def build_method(cfg: AlgorithmConfig, shapes: EnvShapes) -> Method:
    """The policy (on the CPU), extensions and spec of ``cfg.method``, sized by ``shapes``."""
    obs_dim, action_dim, history_length = shapes.obs_dim, shapes.action_dim, shapes.history_length
    if cfg.method == "ppo":
        return Method(ActorCritic(obs_dim, action_dim, cfg.network), {}, MethodSpec("ppo", False))
    if cfg.method not in BLOCKS:
        raise ValueError(f"unknown method {cfg.method!r}")
    blocks = {name: _block(name, cfg, shapes) for name in BLOCKS[cfg.method]}
    him = cfg.method == "him"
    policy = LatentActorCritic(
        cfg.method, obs_dim, action_dim, history_length, blocks, cfg.network,
        critic_sees_latents=not him,
        critic_privileged=_privileged_critic(cfg, shapes) if him else None,
    )
    extensions = {name: _extension(name, block, cfg) for name, block in policy.blocks.items()}
    return Method(policy, extensions, MethodSpec(cfg.method, True, policy.extra_fields))


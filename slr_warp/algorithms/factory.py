"""Build the policy and its PPO, and the rollout storage, for a method name.

Methods (``AlgorithmConfig.method``) and what each one trains are listed in
:mod:`slr_warp.algorithms.methods.spec`; the networks are sized by the env's :class:`EnvShapes`.
"""

from __future__ import annotations

import torch

from slr_warp.algorithms.config import AlgorithmConfig
from slr_warp.algorithms.methods.spec import MethodSpec, build_method
from slr_warp.algorithms.ppo import PPO
from slr_warp.algorithms.shapes import EnvShapes
from slr_warp.algorithms.storage import RolloutStorage


def build_algorithm_and_spec(
    cfg: AlgorithmConfig, shapes: EnvShapes, device: torch.device | str = "cpu"
) -> tuple[PPO, MethodSpec]:
    """The method's policy on ``device`` wrapped in PPO with its extensions, and its spec.

    Extension names (log prefixes): ``"slr"`` (triplet loss), ``"explicit"``,
    ``"implicit"``, ``"him"``; plain ``"ppo"`` has none.
    """
    method = build_method(cfg, shapes)
    return PPO(method.policy.to(device), cfg.ppo, method.extensions), method.spec


def build_algorithm(cfg: AlgorithmConfig, shapes: EnvShapes, device: torch.device | str = "cpu") -> PPO:
    """The method's policy on ``device`` wrapped in PPO with the method's extensions."""
    return build_algorithm_and_spec(cfg, shapes, device)[0]


def method_spec(cfg: AlgorithmConfig, shapes: EnvShapes) -> MethodSpec:
    """The :class:`MethodSpec` of ``cfg.method``; leaves the global torch RNG untouched."""
    with torch.random.fork_rng(devices=[]):
        return build_method(cfg, shapes).spec


def build_storage(
    cfg: AlgorithmConfig,
    num_envs: int,
    shapes: EnvShapes,
    device: torch.device | str = "cpu",
    spec: MethodSpec | None = None,
) -> RolloutStorage:
    """Rollout storage sized by ``cfg.ppo.num_steps_per_env``; keeps histories and the
    method's extras as ``spec`` (built from ``cfg`` when not given) asks."""
    spec = spec or method_spec(cfg, shapes)
    history_shape = (shapes.history_length, shapes.obs_dim) if spec.uses_history else None
    return RolloutStorage(
        cfg.ppo.num_steps_per_env, num_envs, shapes.obs_dim, history_shape, shapes.action_dim, device,
        extra_fields=spec.extra_fields,
    )

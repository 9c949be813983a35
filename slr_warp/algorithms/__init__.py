"""PPO and the representation-learning modules that plug into it.

Names resolve on first use, so ``slr_warp.algorithms.config`` (plain dataclasses) loads without torch: the
command lines check their flags and config before the networks' imports.
"""

from __future__ import annotations

import importlib

_SUBMODULE = {
    "AlgorithmConfig": "config",
    "explicit_baseline": "config",
    "ExplicitConfig": "config",
    "him_baseline": "config",
    "HIMConfig": "config",
    "implicit_baseline": "config",
    "ImplicitConfig": "config",
    "NetworkConfig": "config",
    "paper_network": "config",
    "paper_ppo": "config",
    "paper_slr": "config",
    "ppo_baseline": "config",
    "PPOConfig": "config",
    "PrivilegedConfig": "config",
    "released_network": "config",
    "released_slr": "config",
    "slr_paper": "config",
    "slr_released": "config",
    "slr_with_explicit": "config",
    "slr_with_implicit": "config",
    "SLRConfig": "config",
    "build_algorithm": "factory",
    "build_algorithm_and_spec": "factory",
    "build_storage": "factory",
    "method_spec": "factory",
    "EnvShapes": "shapes",
    "LatentActorCritic": "methods",
    "MethodSpec": "methods",
    "ActorCritic": "networks",
    "mlp": "networks",
    "PolicyEvaluation": "networks",
    "PolicyStep": "networks",
    "Extension": "ppo",
    "gaussian_kl": "ppo",
    "PPO": "ppo",
    "sample_negative_indices": "slr",
    "SLRLoss": "slr",
    "triplet_loss_paper": "slr",
    "triplet_loss_released": "slr",
    "Batch": "storage",
    "RolloutStorage": "storage",
}

__all__ = sorted(_SUBMODULE)


def __getattr__(name: str):
    if name not in _SUBMODULE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_SUBMODULE[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_SUBMODULE))

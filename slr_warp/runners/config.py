"""The whole run's configuration: env + algorithm + runner, saved as JSON with every run."""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from dataclasses import dataclass, field
from typing import Any

from slr_warp.algorithms.config import (
    AlgorithmConfig,
    explicit_baseline,
    him_baseline,
    implicit_baseline,
    ppo_baseline,
    slr_paper,
    slr_released,
    slr_with_explicit,
    slr_with_implicit,
)
from slr_warp.envs.config import EnvConfig, go2_env

ALGORITHMS = {
    "slr": slr_paper,
    "slr-released": slr_released,
    "ppo": ppo_baseline,
    "implicit": implicit_baseline,
    "explicit": explicit_baseline,
    "slr_explicit": slr_with_explicit,
    "slr_implicit": slr_with_implicit,
    "him": him_baseline,
}
"""Method names accepted by ``--algo`` and the functions building their configs
(``ppo`` is also the paper's "SLR w/o latent")."""


@dataclass
class RunnerConfig:
    """Loop length, logging and checkpoints (rsl_rl-style defaults; the paper trains 6000 iterations)."""

    max_iterations: int = 6000
    save_interval: int = 100
    experiment: str = "go2_slr"
    # replay the rollout's policy inference as a CUDA graph (CUDA only; a failed capture raises)
    capture_policy: bool = False
    # replay each PPO minibatch step as a CUDA graph (CUDA, one process; a failed capture raises)
    capture_update: bool = False
    # a fresh run starts every env at a random step of its episode (legged_gym, Isaac Lab and the
    # released SLR code train with init_at_random_ep_len=True), so time-outs come spread out
    random_episode_start: bool = True


@dataclass
class TrainConfig:
    """Everything that defines a run. ``terrain`` is "plane" or a terrain spec (see --terrain)."""

    algo: str = "slr"
    seed: int = 1
    terrain: str = "rough"
    env: EnvConfig = field(default_factory=go2_env)
    algorithm: AlgorithmConfig = field(default_factory=slr_paper)
    runner: RunnerConfig = field(default_factory=RunnerConfig)


def train_config(algo: str = "slr", num_envs: int = 4096, seed: int = 1, terrain: str = "rough") -> TrainConfig:
    """A run with the paper's defaults for method ``algo``."""
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown --algo '{algo}': choose one of {', '.join(ALGORITHMS)}")
    return TrainConfig(
        algo=algo,
        seed=seed,
        terrain=terrain,
        env=go2_env(num_envs=num_envs, seed=seed),
        algorithm=ALGORITHMS[algo](),
    )


def to_dict(cfg: Any) -> dict:
    """Plain JSON-compatible dict of a (nested) config dataclass."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def to_json(cfg: Any) -> str:
    """Indented JSON text of a config dataclass."""
    return json.dumps(to_dict(cfg), indent=2, sort_keys=True)


def _build(cls: type, data: dict) -> Any:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        value, hint = data[f.name], hints[f.name]
        if dataclasses.is_dataclass(hint):
            value = _build(hint, value)
        elif typing.get_origin(hint) is tuple or (
            isinstance(hint, types.GenericAlias) and hint.__origin__ is tuple
        ):
            value = tuple(value)
        kwargs[f.name] = value
    return cls(**kwargs)


def from_dict(data: dict) -> TrainConfig:
    """Inverse of :func:`to_dict` for a TrainConfig."""
    return _build(TrainConfig, data)


MISSING = "<missing>"


def config_differences(a: dict, b: dict, prefix: str = "", defaults: dict | None = None) -> list[str]:
    """Dotted keys whose values differ between two config dicts.

    With ``defaults`` (a dict of the same shape), a key absent from ``a`` (a config saved before
    the key existed) counts as equal when ``b`` holds the default value.
    """
    out = []
    for key in sorted(set(a) | set(b)):
        name = f"{prefix}{key}"
        va, vb = a.get(key, MISSING), b.get(key, MISSING)
        default = defaults.get(key, MISSING) if isinstance(defaults, dict) else MISSING
        if isinstance(va, dict) and isinstance(vb, dict):
            out += config_differences(va, vb, name + ".", default if isinstance(default, dict) else None)
        elif va == MISSING and default != MISSING and vb == default:
            continue
        elif va != vb:
            out.append(f"{name}: {_brief(va)} != {_brief(vb)}")
    return out


def _brief(value, limit: int = 80) -> str:
    """``repr`` of one config value, a whole section shortened to its keys."""
    if value is MISSING:
        return "(missing)"
    if isinstance(value, dict):
        text = "{" + ", ".join(map(str, value)) + "}"
        return f"section {text if len(text) <= limit else text[:limit - 4] + '...}'}"
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."

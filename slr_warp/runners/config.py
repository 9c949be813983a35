"""The whole run's configuration: env + algorithm + runner, saved as JSON with every run."""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any

from slr_warp.algorithms.config import (
    AlgorithmConfig,
    explicit_baseline,
    explicit_with_velocity,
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
    "explicit-velocity": explicit_with_velocity,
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
    # the checkpoint whose weights a new run started from (an imported policy), else empty
    init_weights: str = ""
    # a warm start of a trained actor beside a fresh critic (a start from imported weights): the
    # first iterations train the critic alone at algorithm.ppo.learning_rate (actor, std and encoder
    # kept), then the adaptive learning rate starts from algorithm.ppo.lr_min and the KL rule raises it
    critic_warmup_iterations: int = 0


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
    algorithm = ALGORITHMS[algo]()
    env = go2_env(num_envs=num_envs, seed=seed)
    env.height_scan = algorithm.privileged.critic_height_scan  # the env measures what the critic reads
    return TrainConfig(algo=algo, seed=seed, terrain=terrain, env=env, algorithm=algorithm)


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
    the key existed) counts as equal when ``b`` holds the default value, and a key absent from
    both ``b`` and the defaults (a field removed since ``a`` was saved) configures nothing.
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
        elif vb == MISSING and defaults is not None and default == MISSING:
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


FLOAT32_MAX = 3.4028234663852886e38

# (dotted key, rule, why): ranges a run needs that the dataclasses' types cannot say
RANGE_RULES = (
    ("algorithm.ppo.gamma", "(0, 1]", "the discount"),
    ("algorithm.ppo.lam", "(0, 1]", "the GAE lambda"),
    ("algorithm.ppo.clip_param", "> 0", "the PPO clip"),
    ("algorithm.ppo.max_grad_norm", "> 0", "the gradient-norm clip (0 would stop all learning)"),
    ("algorithm.ppo.desired_kl", "> 0", "the adaptive learning rate's KL target"),
    ("algorithm.ppo.adam_eps", "> 0", "Adam's epsilon"),
    ("algorithm.ppo.value_loss_coef", ">= 0", "the value-loss weight"),
    ("env.rewards.tracking_sigma", "> 0", "the tracking terms' shaping scale"),
    ("env.observations.clip", "> 0", "the observation clip"),
    ("env.episode_length_s", "> 0", "the episode length"),
)


def _check(value: float, rule: str) -> bool:
    if rule == "(0, 1]":
        return 0.0 < value <= 1.0
    if rule == "> 0":
        return value > 0.0
    return value >= 0.0


def _floats(obj, prefix: str = ""):
    """(dotted key, value) of every float in a nested config dataclass (tuples included)."""
    for f in dataclasses.fields(obj):
        value, key = getattr(obj, f.name), f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            yield from _floats(value, key + ".")
        elif isinstance(value, float):
            yield key, value
        elif isinstance(value, tuple):
            for i, item in enumerate(value):
                if isinstance(item, float):
                    yield f"{key}[{i}]", item


def config_problems(cfg: TrainConfig) -> list[str]:
    """What makes ``cfg`` unrunnable before anything is built: a float that is not finite in
    float32 (the kernels' and networks' precision), or a value outside its range."""
    problems = [f"{key} = {value!r} is not a finite float32 (|x| <= 3.4e38): it would overflow to inf or NaN "
                "in the simulation or the networks"
                for key, value in _floats(cfg) if not math.isfinite(value) or abs(value) > FLOAT32_MAX]
    for key, rule, what in RANGE_RULES:
        value = cfg
        for part in key.split("."):
            value = getattr(value, part)
        if not _check(float(value), rule):
            problems.append(f"{key} ({what}) must be {rule.replace('(0, 1]', 'in (0, 1]')}, got {value!r}")
    return problems


def memory_estimate_bytes(cfg: TrainConfig) -> int:
    """A lower bound of the memory a run needs: the rollout storage (observations, their history and
    the next step's, actions, Gaussian parameters, values, returns) plus the simulation state, about
    32 KB a world."""
    obs, actions = 45, 12
    history = cfg.env.observations.history_length * obs
    per_step = obs + 2 * history + 3 * actions + 8  # o, o^H, o^H_{t+1}, action/mean/std, reward/done/value/...
    per_env = 4 * cfg.algorithm.ppo.num_steps_per_env * per_step + 32 * 1024
    return cfg.env.num_envs * per_env

"""The whole run's configuration: env + algorithm + runner, saved as JSON with every run."""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Sequence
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
from slr_warp.algorithms.shapes import EnvShapes
from slr_warp.config_fields import checked, one_of, ranged, text
from slr_warp.config_fields import config_problems as declared_problems
from slr_warp.envs.config import EnvConfig, go2_env
from slr_warp.terrains.config import spec_problem


def env_shapes(env_cfg: EnvConfig) -> EnvShapes:
    """The sizes of the Go2Env that ``env_cfg`` builds (``EnvShapes.of`` that env), without building it."""
    from slr_warp.envs.observations import OBS_DIM  # the env's modules load Warp: not on a config's import
    from slr_warp.envs.privileged import PRIVILEGED_DIM
    from slr_warp.kernels.terrain_height import SCAN_X, SCAN_Y
    from slr_warp.robots.go2 import JOINT_COUNT

    scan = len(SCAN_X) * len(SCAN_Y) if env_cfg.height_scan else 0
    return EnvShapes(OBS_DIM, JOINT_COUNT, env_cfg.observations.history_length, PRIVILEGED_DIM, scan)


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

    max_iterations: int = ranged(6000, ">= 1")
    save_interval: int = ranged(100, ">= 1")
    experiment: str = text("go2_slr")
    # replay the rollout's policy inference as a CUDA graph (CUDA only; a failed capture raises)
    capture_policy: bool = False
    # replay each PPO minibatch step as a CUDA graph (CUDA, one process; a failed capture raises)
    capture_update: bool = False
    # a fresh run starts every env at a random step of its episode (legged_gym, Isaac Lab and the
    # released SLR code train with init_at_random_ep_len=True), so time-outs come spread out
    random_episode_start: bool = True
    # the checkpoint whose weights a new run started from (an imported policy), else None
    init_weights: str | None = checked(None, lambda path: None, "a checkpoint path or nothing")
    # a warm start of a trained actor beside a fresh critic (a start from imported weights): the
    # first iterations train the critic alone at algorithm.ppo.learning_rate (actor, std and encoder
    # kept), then the adaptive learning rate starts from algorithm.ppo.lr_min and the KL rule raises it
    critic_warmup_iterations: int = ranged(0, ">= 0")


WEIGHTS_START_WARMUP = 10
"""``runner.critic_warmup_iterations`` of a run started from imported weights unless set: enough
for a fresh critic to fit the trained policy's returns (value loss 0.035 -> 0.006 in 9 iterations,
docs/experiments/2026-12-22-fine-tune-authors-policy.md)."""


@dataclass
class TrainConfig:
    """Everything that defines a run. ``terrain`` is "plane" or a terrain spec (see --terrain)."""

    algo: str = one_of("slr", ALGORITHMS)
    seed: int = ranged(1, "[0, 2147483647]", "a 32-bit seed")
    terrain: str = checked("rough", spec_problem)
    env: EnvConfig = field(default_factory=go2_env)
    algorithm: AlgorithmConfig = field(default_factory=slr_paper)
    runner: RunnerConfig = field(default_factory=RunnerConfig)

    def relation_problems(self, prefix: str = "") -> list[str]:
        """What the sections need of each other."""
        ppo = self.algorithm.ppo
        samples = self.env.num_envs * ppo.num_steps_per_env
        if samples < ppo.num_mini_batches:
            return [f"a rollout of {samples} samples (--num-envs x algorithm.ppo.num_steps_per_env) cannot fill "
                    f"{ppo.num_mini_batches} minibatches (algorithm.ppo.num_mini_batches)"]
        if self.algorithm.privileged.critic_height_scan and not self.env.height_scan:
            return ["algorithm.privileged.critic_height_scan needs the env's height scan: set env.height_scan = true"]
        return []


def train_config(algo: str = "slr", num_envs: int = 4096, seed: int = 1, terrain: str = "rough") -> TrainConfig:
    """A run with the paper's defaults for method ``algo``."""
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown --algo '{algo}': choose one of {', '.join(ALGORITHMS)}")
    algorithm = ALGORITHMS[algo]()
    env = go2_env(num_envs=num_envs, seed=seed)
    env.height_scan = algorithm.privileged.critic_height_scan  # the env measures what the critic reads
    return TrainConfig(algo=algo, seed=seed, terrain=terrain, env=env, algorithm=algorithm)


class ConfigError(ValueError):
    """Settings that give no runnable configuration (one line, naming what to change)."""


def build_config(algo: str = "slr", *, num_envs: int = 4096, seed: int = 1, terrain: str = "rough",
                 randomization: str = "paper", control: str = "paper", termination: str = "paper",
                 spawn: str = "paper", arch: str | None = None, kp: float | None = None, kd: float | None = None,
                 non_colliding: Sequence[str] = (), overrides: Sequence[str] = (),
                 max_iterations: int | None = None, save_interval: int | None = None,
                 capture_policy: bool = False, capture_update: bool = False) -> TrainConfig:
    """A run's configuration, the way every command builds one (``train_slr.py``'s flags by name):
    method ``algo``'s paper defaults, then the presets ``randomization``, ``control``,
    ``termination`` and ``spawn`` (``envs.config``) and the network sizes ``arch``
    (``algorithms.config.ARCHITECTURES``; None: the method's own), the gains, the leg geoms that collide with
    nothing, the ``--set`` items ``overrides`` (``"KEY=VALUE"``) and the loop settings (None: the
    default). The result is checked whole against every field's declared range and the sections'
    relations. Raises :class:`ConfigError` with the first problem, naming the flag or key."""
    from slr_warp.algorithms.config import ARCHITECTURE_FIELDS, ARCHITECTURES
    from slr_warp.envs.config import CONTROLS, RANDOMIZATIONS, SPAWNS, TERMINATIONS
    from slr_warp.robots.go2 import leg_geoms
    from slr_warp.runners.overrides import FLAG_KEYS, OverrideError, apply_overrides

    for flag, name, presets in (("--algo", algo, ALGORITHMS), ("--randomization", randomization, RANDOMIZATIONS),
                                ("--control", control, CONTROLS), ("--termination", termination, TERMINATIONS),
                                ("--spawn", spawn, SPAWNS), ("--arch", arch or "paper", ARCHITECTURES)):
        if name not in presets:
            raise ConfigError(f"unknown {flag} {name!r}: use one of {', '.join(presets)}")
    cfg = train_config(algo, num_envs=num_envs, seed=seed, terrain=terrain)
    cfg.env.randomization = RANDOMIZATIONS[randomization]()
    cfg.env.termination = TERMINATIONS[termination]()
    cfg.env.init_state = SPAWNS[spawn]()
    for name, value in CONTROLS[control].items():
        setattr(cfg.env, name, value)
    if arch is not None:
        preset = ARCHITECTURES[arch]()
        for name in ARCHITECTURE_FIELDS:
            setattr(cfg.algorithm.network, name, getattr(preset, name))
    cfg.env.kp = cfg.env.kp if kp is None else kp
    cfg.env.kd = cfg.env.kd if kd is None else kd
    cfg.env.non_colliding_geoms = tuple(non_colliding)
    try:
        apply_overrides(cfg, [overrides] if isinstance(overrides, str) else overrides)
    except OverrideError as exc:
        raise ConfigError(str(exc)) from None
    cfg.runner.max_iterations = cfg.runner.max_iterations if max_iterations is None else max_iterations
    cfg.runner.save_interval = cfg.runner.save_interval if save_interval is None else save_interval
    cfg.runner.capture_policy, cfg.runner.capture_update = capture_policy, capture_update
    problems = config_problems(cfg, FLAG_KEYS)
    if problems:
        raise ConfigError(problems[0])
    cfg.env.non_colliding_geoms = leg_geoms(cfg.env.non_colliding_geoms)  # saved as geom names
    return cfg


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


def config_problems(cfg: TrainConfig, names: dict[str, str] | None = None) -> list[str]:
    """What makes ``cfg`` unrunnable before anything is built: a value of the wrong type, outside
    the range its field declares, a float that is not finite in float32, or sections that do not
    fit together (:func:`slr_warp.config_fields.config_problems`); ``names`` shows some keys as
    the flags that set them."""
    return declared_problems(cfg, names=names)

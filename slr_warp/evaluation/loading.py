"""Load trained policies for evaluation: training checkpoints and exported TorchScript files.

A checkpoint (``model_N.pt`` from the runner) holds the run's config as JSON text and the PPO
state dict; :func:`load_policy` rebuilds the method's actor-critic from that config and loads its
weights (``weights_only=True``). An exported TorchScript policy (``policy.pt`` from
``slr_warp.export``) carries its metadata as the extra file ``metadata.json``;
:func:`load_actor` accepts either and returns one callable interface for rollouts.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from slr_warp.envs.config import EnvConfig, go2_env, validate
from slr_warp.envs.observations import OBS_DIM
from slr_warp.envs.pd_control import joint_action_scales
from slr_warp.robots.go2 import JOINT_COUNT as ACTION_DIM
from slr_warp.runners import checkpoint as ckpt
from slr_warp.runners.config import TrainConfig, env_shapes, from_dict


__all__ = [
    "EvaluationError", "LoadedActor", "has_latent", "is_torchscript", "load_actor", "load_policy",
    "read_checkpoint", "require_latent",
]


class EvaluationError(ValueError):
    """Bad evaluation input: a missing or foreign file, a method without a latent, bad options."""


def load_policy(checkpoint_path: str | Path, device: str | torch.device = "cpu") -> tuple[nn.Module, TrainConfig]:
    """Rebuild the policy of a training checkpoint from its saved config.

    Args:
        checkpoint_path: a ``model_N.pt`` written by ``OnPolicyRunner.save``.
        device: where the policy's parameters go.

    Returns:
        (policy in eval mode: ``LatentActorCritic`` or ``ActorCritic``, the run's ``TrainConfig``).

    Raises:
        EvaluationError: the file is missing, unreadable, or not a slr-warp training checkpoint.
    """
    from slr_warp.algorithms.factory import build_algorithm

    path = Path(checkpoint_path)
    state, cfg = read_checkpoint(path, device)
    try:
        alg = build_algorithm(cfg.algorithm, env_shapes(cfg.env), device)
        alg.load_state_dict(state["algorithm"], load_optimizer=False)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise EvaluationError(f"cannot rebuild the policy of '{path}': {exc}") from exc
    policy = alg.policy.eval()
    policy.requires_grad_(False)
    return policy, cfg


def read_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> tuple[dict, TrainConfig]:
    """(the checkpoint's contents, its run's config), read whole: its records' checksums, finite
    weights (:func:`slr_warp.runners.checkpoint.read`) and the saved config.

    Raises:
        EvaluationError: the file is missing, damaged, non-finite or not a slr-warp training checkpoint.
    """
    path = Path(path)
    try:
        state = ckpt.read(path, map_location=device)
    except ckpt.CheckpointError as exc:
        raise EvaluationError(str(exc)) from exc
    if "config" not in state or "algorithm" not in state or "model" not in state["algorithm"]:
        raise EvaluationError(f"'{path}' is not a slr-warp training checkpoint (no saved config or weights)")
    try:
        cfg = from_dict(json.loads(state["config"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise EvaluationError(f"'{path}' holds a config that is no run's ({exc})") from exc
    return state, cfg


def has_latent(policy: nn.Module) -> bool:
    """True when ``policy`` has an encoder z = phi(o^H) (SLR)."""
    return callable(getattr(policy, "encode", None))


def require_latent(policy: nn.Module, method: str) -> None:
    """Raise EvaluationError unless ``policy`` has a latent."""
    if not has_latent(policy):
        raise EvaluationError(
            f"method '{method}' has no latent representation: latent analysis needs an SLR checkpoint"
        )


def is_torchscript(path: str | Path) -> bool:
    """True when ``path`` is a TorchScript archive (a zip with a ``code/`` folder)."""
    try:
        with zipfile.ZipFile(path) as archive:
            return any("/code/" in name for name in archive.namelist())
    except (zipfile.BadZipFile, OSError):
        return False


@dataclass
class LoadedActor:
    """A policy ready for rollouts in ``Go2Env``, whatever file it came from.

    Attributes:
        act: (obs (N, 45), history (N, H, 45)) -> raw actions (N, 12), the env's action input.
        method: ``"slr"`` or ``"ppo"``.
        env_cfg: the env config the policy was trained with (a default Go2 config with the
            exported action settings and PD gains for TorchScript files).
        source: the loaded file.
        policy: the actor-critic module (checkpoints only, else None).
        train_cfg: the run's config (checkpoints only, else None).
    """

    act: Callable[[Tensor, Tensor], Tensor]
    method: str
    env_cfg: EnvConfig
    source: Path
    policy: nn.Module | None = None
    train_cfg: TrainConfig | None = None


def load_actor(path: str | Path, device: str | torch.device = "cpu") -> LoadedActor:
    """Load a training checkpoint or an exported TorchScript policy for rollouts."""
    path = Path(path)
    if not path.is_file():
        raise EvaluationError(f"policy file '{path}' does not exist")
    if is_torchscript(path):
        return _load_torchscript(path, device)
    policy, cfg = load_policy(path, device)

    def act(obs: Tensor, history: Tensor) -> Tensor:
        return policy.act_inference(obs, history if has_latent(policy) else None)

    return LoadedActor(act, cfg.algorithm.method, cfg.env, path, policy, cfg)


def _load_torchscript(path: Path, device: str | torch.device) -> LoadedActor:
    extra = {"metadata.json": ""}
    try:
        module = torch.jit.load(str(path), map_location=device, _extra_files=extra)
    except RuntimeError as exc:
        raise EvaluationError(f"'{path}' is not a loadable TorchScript policy: {exc}") from exc
    if not extra["metadata.json"]:
        raise EvaluationError(f"'{path}' has no metadata.json: export it with slr_warp.export")
    meta: dict[str, Any] = json.loads(extra["metadata.json"])
    if int(meta.get("observation_dim", -1)) != OBS_DIM:
        raise EvaluationError(
            f"'{path}' reads {meta.get('observation_dim')} observation values, the env gives {OBS_DIM}"
        )
    env_cfg = go2_env(num_envs=1)
    base_scale = float(meta["action_scale"])
    joint_scale = meta.get("joint_action_scale", [base_scale] * ACTION_DIM)  # format 1: one scale
    weight = float(meta.get("action_filter", 0.0))
    env_cfg = dataclasses.replace(
        env_cfg,
        kp=float(meta["kp"][0]),
        kd=float(meta["kd"][0]),
        action_scale=base_scale,
        hip_action_scale=float(meta.get("hip_action_scale", 1.0)),
        action_filter=weight,
        action_clip=float(meta["action_clip"]),
        observations=dataclasses.replace(env_cfg.observations, history_length=int(meta["history_length"])),
    )
    try:
        validate(env_cfg)
    except ValueError as exc:
        raise EvaluationError(f"'{path}' has unusable action settings: {exc}") from exc
    if not np.allclose(joint_action_scales(env_cfg), joint_scale):
        raise EvaluationError(
            f"'{path}': joint_action_scale {joint_scale} is not action_scale x hip_action_scale on the hips"
        )
    scale = torch.tensor(joint_scale, dtype=torch.float32, device=device)
    default = torch.tensor(meta["default_joint_pos"], dtype=torch.float32, device=device)
    clip = float(meta["action_clip"])
    raw = meta["output"]["name"] == "actions"

    def act(obs: Tensor, history: Tensor) -> Tensor:
        out = module(history)
        if raw:
            return out
        # targets = default + scale * ((1 - w) clip(a) + w clip(a_prev)): invert (exact while |a| < clip)
        blended = (out - default) / scale
        if weight > 0.0:
            previous = torch.clamp(history[:, -1, OBS_DIM - ACTION_DIM:], -clip, clip)
            blended = (blended - weight * previous) / (1.0 - weight)
        return blended

    return LoadedActor(act, str(meta["method"]), env_cfg, path)

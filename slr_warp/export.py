"""Export a trained policy for deployment: TorchScript, ONNX and a JSON description.

The exported module takes only what the robot measures, the proprioceptive history
``obs_history`` (B, H, 45) float32, oldest to newest (o_t is the last row), and returns joint
position targets (B, 12) in radians, tree order::

    targets = default_joint_pos + joint_action_scale * ((1 - w) clip(mean) + w clip(a_prev))

where ``clip`` limits to [-action_clip, action_clip], ``joint_action_scale`` is the per-joint
scale (one value for all joints with the paper's control), ``w`` is the action filter's weight
of the previous action ``a_prev`` (0 with the paper's control), read from the newest
observation's last-action block, and ``mean`` is the actor's deterministic action:
``actor([o_t, encoder(o^H)])`` for SLR and the latent methods (implicit: the student
phi(o^H); explicit: the estimator; HIM: [v~, z]; combined methods: the concatenation) and
``actor(o_t)`` for plain PPO. The critic, the SLR transition model, the implicit teacher and
HIM's target encoder and prototypes are left out: nothing privileged can reach the exported
graph. With ``raw_actions=True`` the module returns ``mean`` itself (B, 12), the quantity that
the next observation's "last action" block holds.

``export_policy`` writes ``<name>.pt``, ``<name>.onnx`` and ``<name>.json`` (joint orders, SDK
index maps, default pose, observation layout and scales, gains, rates); the JSON text is also
stored inside the TorchScript archive as the extra file ``metadata.json``.
"""

from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from slr_warp.algorithms.methods.policy import LatentActorCritic
from slr_warp.algorithms.networks import ActorCritic, flatten_history
from slr_warp.envs.config import EnvConfig
from slr_warp.envs.observations import observation_scales
from slr_warp.envs.pd_control import joint_action_scales
from slr_warp.robots import go2
from slr_warp.outputs import replace_atomically

__all__ = [
    "DeployablePolicy", "OBSERVATION_LAYOUT", "ONNX_OPSET", "export_policy", "method_name",
    "policy_metadata",
]

ONNX_OPSET = 17
"""ONNX opset of the exported graph."""

INPUT_NAME = "obs_history"
TARGETS_NAME = "joint_targets"
ACTIONS_NAME = "actions"

OBSERVATION_LAYOUT: tuple[tuple[str, int, str], ...] = (
    ("base_ang_vel", 3, "base angular velocity in the base frame (rad/s) x scale"),
    ("projected_gravity", 3, "unit gravity vector (0, 0, -1) rotated into the base frame"),
    ("commands", 3, "commanded vx, vy (m/s) and yaw rate (rad/s) x scale"),
    ("joint_pos", 12, "joint position minus default_joint_pos (rad) x scale, tree order"),
    ("joint_vel", 12, "joint velocity (rad/s) x scale, tree order"),
    ("last_action", 12, "previous raw policy action a_(t-1) (before clip and scale), tree order; from "
                        "joint targets: a_t = ((target - default_joint_pos) / joint_action_scale - "
                        "action_filter * clip(a_(t-1))) / (1 - action_filter)"),
)
"""Blocks of o_t in order: (name, size, meaning); 45 values in all."""


TARGET_RULE = (
    "targets = default_joint_pos + joint_action_scale * ((1 - action_filter) * clip(a_t) + action_filter * "
    "clip(a_(t-1))) with clip(x) = clamp(x, -action_clip, action_clip) and a_(t-1) the last_action block of o_t"
)
"""How joint targets follow from the actions (the env's PD target, the exported module's output)."""


def method_name(policy: nn.Module) -> str:
    """``"ppo"`` for :class:`ActorCritic`, the method's name (``"slr"``, ``"explicit"``, ``"him"``,
    ...) for a :class:`LatentActorCritic`."""
    if isinstance(policy, ActorCritic):
        return "ppo"
    if isinstance(policy, LatentActorCritic):
        return policy.method
    raise TypeError(f"cannot export a {type(policy).__name__}: expected ActorCritic or LatentActorCritic")


def _deployed_encoder(policy: nn.Module) -> nn.Module | None:
    """The module flat history (B, H*O) -> actor latent of ``policy``; None for plain PPO."""
    return policy.inference_encoder() if isinstance(policy, LatentActorCritic) else None


class DeployablePolicy(nn.Module):
    """Proprioception in, joint targets (or raw actions) out; a copy of the actor (and encoder).

    Args:
        policy: a trained :class:`ActorCritic` or :class:`LatentActorCritic`; it is copied,
            never modified.
        default_joint_pos: (12,) nominal joint angles (rad), tree order.
        action_scale: rad per unit action, one value or (12,) per joint.
        action_clip: actions are clipped to [-action_clip, action_clip] before scaling.
        history_length: rows H of ``obs_history``; must match the encoder's input.
        raw_actions: return the actor's mean action (B, 12) instead of joint targets.
        action_filter: weight ``w`` of the previous action in the targets, in [0, 1).
    """

    def __init__(
        self,
        policy: nn.Module,
        default_joint_pos: Tensor | Any,
        action_scale: float | Any,
        action_clip: float,
        history_length: int,
        *,
        raw_actions: bool = False,
        action_filter: float = 0.0,
    ) -> None:
        super().__init__()
        self.method = method_name(policy)
        self.obs_dim = int(policy.obs_dim)
        self.action_dim = int(policy.action_dim)
        self.history_length = int(history_length)
        encoder = _deployed_encoder(policy)
        if encoder is not None and policy.history_length != self.history_length:
            raise ValueError(
                f"the encoder reads {policy.history_length} observations, history_length is {history_length}"
            )
        device = policy.log_std.device
        self.actor = _frozen_copy(policy.actor)
        self.encoder = _frozen_copy(encoder) if encoder is not None else None
        if isinstance(default_joint_pos, Tensor):
            default = default_joint_pos.detach().to(device, torch.float32).reshape(-1)
        else:
            default = torch.from_numpy(np.array(default_joint_pos, dtype=np.float32).reshape(-1)).to(device)
        if default.numel() != self.action_dim:
            raise ValueError(
                f"default_joint_pos has {default.numel()} values, the policy {self.action_dim} actions"
            )
        self.register_buffer("default_joint_pos", default.clone())
        scale = torch.as_tensor(np.array(action_scale, dtype=np.float32)).to(device).reshape(-1)
        if scale.numel() not in (1, self.action_dim):
            raise ValueError(f"action_scale has {scale.numel()} values: give one or {self.action_dim}")
        self.register_buffer("joint_action_scale", scale.expand(self.action_dim).clone())
        self.action_clip = float(action_clip)
        self.raw_actions = bool(raw_actions)
        if not 0.0 <= action_filter < 1.0:
            raise ValueError(f"action_filter must lie in [0, 1), got {action_filter}")
        self.action_filter = float(action_filter)
        self.last_action_start = self.obs_dim - self.action_dim  # the last block of o_t

    @classmethod
    def from_env_config(
        cls, policy: nn.Module, env_cfg: EnvConfig, *, raw_actions: bool = False
    ) -> DeployablePolicy:
        """Wrap ``policy`` with the Go2 default pose and the action settings of ``env_cfg``."""
        return cls(
            policy, go2.DEFAULT_JOINT_POS, joint_action_scales(env_cfg), env_cfg.action_clip,
            env_cfg.observations.history_length, raw_actions=raw_actions, action_filter=env_cfg.action_filter,
        )

    @property
    def output_name(self) -> str:
        """Name of the output in the exported graph: ``joint_targets`` or ``actions``."""
        return ACTIONS_NAME if self.raw_actions else TARGETS_NAME

    def mean_action(self, obs_history: Tensor) -> Tensor:
        """The actor's deterministic action (B, 12) from ``obs_history`` (B, H, 45)."""
        obs = obs_history[:, -1, :]
        if self.encoder is None:
            return self.actor(obs)
        latent = self.encoder(flatten_history(obs_history))
        return self.actor(torch.cat((obs, latent), dim=-1))

    def forward(self, obs_history: Tensor) -> Tensor:
        """Joint targets (B, 12) in rad, tree order (raw actions with ``raw_actions``)."""
        mean = self.mean_action(obs_history)
        if self.raw_actions:
            return mean
        blended = torch.clamp(mean, -self.action_clip, self.action_clip)
        if self.action_filter > 0.0:
            previous = obs_history[:, -1, self.last_action_start:]
            previous = torch.clamp(previous, -self.action_clip, self.action_clip)
            blended = (1.0 - self.action_filter) * blended + self.action_filter * previous
        return self.default_joint_pos + self.joint_action_scale * blended


def _frozen_copy(module: nn.Module) -> nn.Module:
    """A deep copy in eval mode with gradients off (the original keeps training)."""
    out = copy.deepcopy(module).float().eval()
    out.requires_grad_(False)
    return out


def _floats(values: Any) -> list[float]:
    """float32 values as the shortest decimals that read back to the same float32 (0.05, not
    0.05000000074505806)."""
    return [float(str(v)) for v in np.asarray(values, dtype=np.float32).reshape(-1)]


def policy_metadata(module: DeployablePolicy, env_cfg: EnvConfig) -> dict[str, Any]:
    """Everything a controller needs to run ``module`` on the robot, JSON-serialisable."""
    scales, _ = observation_scales(env_cfg)
    layout, start = [], 0
    for block, size, meaning in OBSERVATION_LAYOUT:
        stop = start + size
        layout.append({
            "name": block, "start": start, "stop": stop, "meaning": meaning,
            "scale": _floats(scales[start:stop]),
        })
        start = stop
    if start != module.obs_dim:
        raise ValueError(f"observation layout has {start} values, the policy reads {module.obs_dim}")
    expected_scale = joint_action_scales(env_cfg)
    if not (np.allclose(module.joint_action_scale.cpu().numpy(), expected_scale)
            and module.action_filter == env_cfg.action_filter):
        raise ValueError("the module's joint_action_scale / action_filter differ from env_cfg's: build it with "
                         "DeployablePolicy.from_env_config(policy, env_cfg)")
    joint_count = go2.JOINT_COUNT
    return {
        "format_version": 2,
        "method": module.method,
        "input": {
            "name": INPUT_NAME, "shape": ["batch", module.history_length, module.obs_dim],
            "dtype": "float32",
            "meaning": "proprioceptive observations, oldest row first, o_t last; after a reset every "
                       "row holds the first observation",
        },
        "output": {
            "name": module.output_name, "shape": ["batch", module.action_dim], "dtype": "float32",
            "meaning": ("raw actions a_t (before clip and scale), tree order; " if module.raw_actions
                        else "joint position targets (rad), tree order; ") + TARGET_RULE,
        },
        "joint_names": list(go2.JOINT_NAMES),
        "sdk_joint_names": list(go2.SDK_JOINT_NAMES),
        "sdk_from_tree": [int(i) for i in go2.SDK_FROM_TREE],
        "tree_from_sdk": [int(i) for i in go2.TREE_FROM_SDK],
        "index_maps_usage": "Gathers: x_sdk = x_tree[sdk_from_tree] turns the policy's targets (tree "
                            "order) into motor_cmd order; x_tree = x_sdk[tree_from_sdk] turns LowState "
                            "motor q/dq (SDK order) into the tree order of the observation.",
        "default_joint_pos": _floats(module.default_joint_pos.cpu().numpy()),
        "history_length": module.history_length,
        "observation_dim": module.obs_dim,
        "observation_layout": layout,
        "observation_scales": _floats(scales),
        "observation_clip": float(env_cfg.observations.clip),
        "action_scale": float(env_cfg.action_scale),
        "joint_action_scale": _floats(expected_scale),
        "hip_action_scale": float(env_cfg.hip_action_scale),
        "action_filter": module.action_filter,
        "action_clip": module.action_clip,
        "kp": [float(env_cfg.kp)] * joint_count,
        "kd": [float(env_cfg.kd)] * joint_count,
        "effort_limit": _floats(go2.EFFORT_LIMIT),
        "units": "rad, rad/s, N m/rad (kp), N m s/rad (kd), N m (effort_limit), s, Hz",
        "control_rate_hz": 1.0 / env_cfg.policy_dt,
        "sim_dt": float(env_cfg.sim_dt),
        "decimation": int(env_cfg.decimation),
    }


def export_policy(
    policy: nn.Module,
    env_cfg: EnvConfig,
    out_dir: str | Path,
    name: str = "policy",
    *,
    raw_actions: bool = False,
) -> dict[str, Path]:
    """Write ``<name>.pt`` (TorchScript), ``<name>.onnx`` and ``<name>.json`` into ``out_dir``.

    ``policy`` is copied to the CPU and left as it was. The ONNX graph has one input
    ``obs_history`` (batch, H, 45) and one output ``joint_targets`` (batch, 12) (``actions`` with
    ``raw_actions``), a dynamic batch axis and opset :data:`ONNX_OPSET`.

    Returns:
        ``{"torchscript": Path, "onnx": Path, "metadata": Path}``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    module = DeployablePolicy.from_env_config(policy, env_cfg, raw_actions=raw_actions).cpu().eval()
    metadata = policy_metadata(module, env_cfg)
    text = json.dumps(metadata, indent=2) + "\n"
    paths = {
        "torchscript": out_dir / f"{name}.pt",
        "onnx": out_dir / f"{name}.onnx",
        "metadata": out_dir / f"{name}.json",
    }
    example = torch.zeros(2, module.history_length, module.obs_dim)
    with torch.no_grad(), warnings.catch_warnings():
        # torch.jit and the TorchScript-based ONNX exporter warn that they are deprecated; the
        # dynamo exporter needs onnxscript, which this project does not depend on.
        warnings.simplefilter("ignore", DeprecationWarning)
        traced = torch.jit.trace(module, (example,))
        # each file appears whole or not at all (a policy copied onto a robot mid-write is not half a file)
        replace_atomically(paths["torchscript"],
                           lambda tmp: torch.jit.save(traced, tmp, _extra_files={"metadata.json": text}))
        replace_atomically(paths["onnx"], lambda tmp: torch.onnx.export(
            module, (example,), tmp, dynamo=False, opset_version=ONNX_OPSET,
            input_names=[INPUT_NAME], output_names=[module.output_name],
            dynamic_axes={INPUT_NAME: {0: "batch"}, module.output_name: {0: "batch"}},
        ))
    replace_atomically(paths["metadata"], lambda tmp: Path(tmp).write_text(text))
    return paths

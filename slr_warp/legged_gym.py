"""Import an SLR policy trained with legged_gym-style code as a slr-warp training checkpoint.

legged_gym-style trainers (the SLR authors' Isaac Gym release among them) export the actor and
the history encoder as two traced TorchScript MLPs. The files give the layer sizes, weights and
activation; what they cannot give -- the joint order of the observations and actions, the
observation layout and scales, the input order of the actor, the order of the history and the
control the policy was trained under -- comes from a named :class:`Convention`
(:data:`CONVENTIONS`, each with its source).

The conversion folds the conventions into the first and last layers, so that the imported
networks read this project's observation o_t (tree joint order, layout of
``kernels/observations.py``) and history o^H (oldest first) and write actions in tree order:

* encoder, first layer: the columns of each history step permuted from their layout to ours
  and multiplied by (their scale / our scale) of the value they read;
* actor, first layer: the same for the o_t columns, moved in front of the latent columns
  (ours reads [o_t, z], theirs [z, o_t]);
* actor, last layer: the rows (and biases) permuted from their joint order to tree order.

The result is an SLR policy (a :class:`~slr_warp.algorithms.methods.policy.LatentActorCritic` over
SLR's latent block) with a fresh critic
and transition model (the files hold neither), saved as iteration 0 of a training run without an
env state: every ``slr-eval`` command reads it, and ``train_slr.py --resume`` starts a fine-tune
from its weights.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from slr_warp.kernels.observations import OBS_DIM, OBS_SLICES
from slr_warp.robots import go2

__all__ = ["CONVENTIONS", "Convention", "LeggedGymImportError", "import_legged_gym", "read_mlp"]

ACTION_DIM = go2.JOINT_COUNT


class LeggedGymImportError(ValueError):
    """The files cannot be imported under the chosen convention (one line, naming what differs)."""


@dataclass(frozen=True)
class Convention:
    """How a legged_gym-style policy reads its inputs and what its actions mean.

    ``observation``: the blocks of the o_t the policy reads, in its order, as (our term name,
    their scale per value). Joint-indexed blocks follow ``joint_names``. Values the policy never
    reads (the base linear velocity at the front of the released 48-value observation) are left
    out. ``actor_input``: the order of the actor's input blocks. ``history_oldest_first``: the
    encoder input is ``history_length`` observations, oldest first (o_t last). ``train_flags``:
    the ``train_slr.py`` presets the policy was trained under (control and randomisation), which
    the imported checkpoint's config carries. ``transition_hidden_dims``: the transition model's
    layers, which the files do not hold (built fresh).
    """

    name: str
    source: str
    joint_names: tuple[str, ...]
    observation: tuple[tuple[str, tuple[float, ...]], ...]
    default_joint_pos: dict[str, float]
    actor_input: tuple[str, str] = ("latent", "obs")
    history_length: int = 10
    history_oldest_first: bool = True
    algo: str = "slr-released"
    control: str = "released"
    randomization: str = "released"
    transition_hidden_dims: tuple[int, ...] = (32,)
    action_clip: float = 100.0
    observation_clip: float = 100.0
    notes: tuple[str, ...] = field(default_factory=tuple)


def _per_joint(value: float) -> tuple[float, ...]:
    return (value,) * ACTION_DIM


SLR_GO2_RELEASED = Convention(
    name="slr-go2",
    source="11chens/SLR-master: configs/go2_config.py, configs/legged_robot_config.py, envs/legged_robot.py "
           "(compute_observations, reindex, _compute_torques, _low_pass_action_filter), "
           "modules/actor_critic_slr.py (extract, encode, act_inference)",
    # reindex() turns the simulator's FL, FR, RL, RR into the Unitree SDK order for observations and actions
    joint_names=go2.SDK_JOINT_NAMES,
    observation=(
        ("base_ang_vel", (0.25,) * 3),
        ("projected_gravity", (1.0,) * 3),
        ("commands", (2.0, 2.0, 0.25)),  # commands_scale = [lin_vel, lin_vel, ang_vel]
        ("joint_pos", _per_joint(1.0)),
        ("joint_vel", _per_joint(0.05)),
        ("last_actions", _per_joint(1.0)),  # action_history_buf[:, -1]: the raw policy output
    ),
    default_joint_pos={
        "FL_hip_joint": 0.1, "RL_hip_joint": 0.1, "FR_hip_joint": -0.1, "RR_hip_joint": -0.1,
        "FL_thigh_joint": 0.8, "RL_thigh_joint": 1.0, "FR_thigh_joint": 0.8, "RR_thigh_joint": 1.0,
        "FL_calf_joint": -1.5, "RL_calf_joint": -1.5, "FR_calf_joint": -1.5, "RR_calf_joint": -1.5,
    },
    notes=(
        "the 48-value observation starts with the base linear velocity (x2.0), which extract() drops",
        "encoder input: history[1:] + o_t, 10 observations oldest first; a reset fills the history with o_t",
        "actor input [z, o_t]; actions in SDK order, clipped at 100, target = default + 0.25 a (hips x0.5) "
        "from 0.8 a_t + 0.2 a_(t-1) (use_filter), Kp 40, Kd 1.0",
    ),
)

CONVENTIONS: dict[str, Convention] = {SLR_GO2_RELEASED.name: SLR_GO2_RELEASED}
"""Conventions accepted by ``slr-eval import legged-gym --convention``."""


@dataclass
class ImportedMLP:
    """The Linear layers of a traced MLP: weights (out, in), biases (out,), the activation's name."""

    weights: list[torch.Tensor]
    biases: list[torch.Tensor]
    activation: str

    @property
    def input_dim(self) -> int:
        return int(self.weights[0].shape[1])

    @property
    def output_dim(self) -> int:
        return int(self.weights[-1].shape[0])

    @property
    def hidden_dims(self) -> tuple[int, ...]:
        return tuple(int(w.shape[0]) for w in self.weights[:-1])


_ACTIVATIONS = {"ELU": "elu", "ReLU": "relu", "Tanh": "tanh", "LeakyReLU": "leaky_relu"}


def read_mlp(path: str | Path, what: str) -> ImportedMLP:
    """The layers of a TorchScript ``nn.Sequential`` of Linear layers with one activation between them."""
    path = Path(path)
    if not path.is_file():
        raise LeggedGymImportError(f"{what} file '{path}' does not exist")
    try:
        module = torch.jit.load(str(path), map_location="cpu")
    except (RuntimeError, ValueError) as exc:
        raise LeggedGymImportError(f"{what} '{path}' is not a TorchScript module: {str(exc).splitlines()[0]}") from exc
    weights, biases, activations = [], [], set()
    for name, child in module.named_children():
        kind = getattr(child, "original_name", type(child).__name__)
        if kind == "Linear":
            weights.append(child.weight.detach().clone().float())
            biases.append(child.bias.detach().clone().float())
        elif kind in _ACTIVATIONS:
            activations.add(_ACTIVATIONS[kind])
        else:
            raise LeggedGymImportError(f"{what} '{path}': layer {name} is a {kind}; expected Linear layers and one "
                               f"activation ({', '.join(_ACTIVATIONS)})")
    if not weights or len(activations) > 1:
        raise LeggedGymImportError(f"{what} '{path}' is not an MLP of Linear layers with one activation")
    for i in range(1, len(weights)):
        if weights[i].shape[1] != weights[i - 1].shape[0]:
            raise LeggedGymImportError(f"{what} '{path}': layer sizes do not chain ({tuple(weights[i - 1].shape)} then "
                               f"{tuple(weights[i].shape)})")
    return ImportedMLP(weights, biases, activations.pop() if activations else "elu")


def observation_map(convention: Convention) -> tuple[np.ndarray, np.ndarray]:
    """For each value j of our o_t: the index of the same quantity in their o_t and the factor
    (their scale / our scale) that turns our value into theirs. (45,) int64, (45,) float32."""
    from slr_warp.envs.config import go2_env
    from slr_warp.envs.observations import observation_scales

    our_scales, _ = observation_scales(go2_env(num_envs=1))
    tree_index = {name: i for i, name in enumerate(go2.JOINT_NAMES)}
    their_position = np.zeros(OBS_DIM, np.int64)
    their_scale = np.zeros(OBS_DIM, np.float32)
    seen, start = set(), 0
    for term, scales in convention.observation:
        if term not in OBS_SLICES or term in seen:
            raise ValueError(f"convention {convention.name}: observation block {term!r} is not one of ours "
                             f"({', '.join(OBS_SLICES)}) or appears twice")
        seen.add(term)
        ours = OBS_SLICES[term]
        size = ours.stop - ours.start
        if len(scales) != size:
            raise ValueError(f"convention {convention.name}: block {term!r} has {len(scales)} scales, ours {size}")
        for k in range(size):  # their k-th value of the block
            j = ours.start + (tree_index[convention.joint_names[k]] if size == ACTION_DIM else k)
            their_position[j] = start + k
            their_scale[j] = scales[k]
        start += size
    if seen != set(OBS_SLICES) or sorted(their_position.tolist()) != list(range(OBS_DIM)):
        raise ValueError(f"convention {convention.name} does not give each of the {OBS_DIM} values once "
                         f"(blocks missing: {sorted(set(OBS_SLICES) - seen)})")
    return their_position, their_scale / our_scales


def _check_convention(convention: Convention) -> None:
    """The parts of the convention that must equal this project's (refused, not folded)."""
    from slr_warp.envs.config import CONTROLS, RANDOMIZATIONS
    from slr_warp.runners.config import ALGORITHMS

    ours = dict(zip(go2.JOINT_NAMES, go2.DEFAULT_JOINT_POS.tolist()))
    differ = [n for n in go2.JOINT_NAMES if not np.isclose(convention.default_joint_pos.get(n, np.nan), ours[n])]
    if differ:
        raise LeggedGymImportError(f"convention {convention.name}: default pose differs from the Go2 model's at "
                           f"{', '.join(differ)}")
    if sorted(convention.joint_names) != sorted(go2.JOINT_NAMES):
        raise LeggedGymImportError(f"convention {convention.name}: joint names are not the Go2's 12 joints")
    for preset, table in ((convention.control, CONTROLS), (convention.randomization, RANDOMIZATIONS),
                          (convention.algo, ALGORITHMS)):
        if preset not in table:
            raise LeggedGymImportError(f"convention {convention.name}: no preset {preset!r}")


def _fold_observation(weight: torch.Tensor, columns: slice, position: np.ndarray, factor: np.ndarray,
                      steps: int, oldest_first: bool) -> torch.Tensor:
    """Our columns of a first layer: their ``columns`` block of ``steps`` observations, each
    step's 45 columns gathered into our layout and scaled; out (rows, steps * 45)."""
    block = weight[:, columns].reshape(weight.shape[0], steps, OBS_DIM)
    if not oldest_first:
        block = block.flip(1)
    gathered = block[:, :, torch.from_numpy(position)] * torch.from_numpy(factor)
    return gathered.reshape(weight.shape[0], steps * OBS_DIM)


def import_legged_gym(
    policy_path: str | Path,
    encoder_path: str | Path,
    convention: Convention = SLR_GO2_RELEASED,
    *,
    action_std: float = 0.3,
    seed: int = 1,
) -> dict[str, Any]:
    """The checkpoint payload (for :func:`slr_warp.runners.checkpoint.write_atomic`) of an SLR
    policy from its two TorchScript files.

    Args:
        policy_path: the actor, (latent + 45) -> 12, e.g. the released ``policy.jit``.
        encoder_path: the history encoder, (H * 45) -> latent, e.g. ``encoder.jit``.
        convention: what the files cannot say (see :data:`CONVENTIONS`).
        action_std: the exploration std of the Gaussian policy (not in the files), used when
            training continues from the checkpoint; evaluation uses the mean action.
        seed: seeds the fresh critic and transition model.

    Raises:
        LeggedGymImportError: a file is missing or is not an MLP of the shapes the convention implies.
    """
    from slr_warp.algorithms.factory import build_algorithm
    from slr_warp.envs.config import CONTROLS, RANDOMIZATIONS
    from slr_warp.runners.config import env_shapes
    from slr_warp.runners.config import to_json, train_config

    if not action_std > 0.0:
        raise LeggedGymImportError(f"action_std must be positive, got {action_std}")
    _check_convention(convention)
    actor = read_mlp(policy_path, "policy")
    encoder = read_mlp(encoder_path, "encoder")
    steps = convention.history_length
    latent = encoder.output_dim
    if encoder.input_dim != steps * OBS_DIM:
        raise LeggedGymImportError(f"encoder '{encoder_path}' reads {encoder.input_dim} values; convention "
                           f"{convention.name} gives {steps} x {OBS_DIM} = {steps * OBS_DIM}")
    if actor.input_dim != latent + OBS_DIM or actor.output_dim != ACTION_DIM:
        raise LeggedGymImportError(f"policy '{policy_path}' maps {actor.input_dim} -> {actor.output_dim} values; an SLR "
                           f"actor over this encoder maps {latent} + {OBS_DIM} -> {ACTION_DIM}")
    if actor.activation != encoder.activation:
        raise LeggedGymImportError(f"the actor uses {actor.activation}, the encoder {encoder.activation}: one activation "
                           "is expected")

    cfg = train_config(convention.algo)
    cfg.env.randomization = RANDOMIZATIONS[convention.randomization]()
    for name, value in CONTROLS[convention.control].items():
        setattr(cfg.env, name, value)
    cfg.env.action_clip = convention.action_clip
    cfg.env.observations.clip = convention.observation_clip
    cfg.env.observations.history_length = steps
    net = cfg.algorithm.network
    net.actor_hidden_dims = actor.hidden_dims
    net.encoder_hidden_dims = encoder.hidden_dims
    net.transition_hidden_dims = convention.transition_hidden_dims
    net.latent_dim = latent
    net.activation = actor.activation
    net.init_noise_std = float(action_std)

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        alg = build_algorithm(cfg.algorithm, env_shapes(cfg.env), "cpu")
    policy = alg.policy
    position, factor = observation_map(convention)
    their_joint = {name: k for k, name in enumerate(convention.joint_names)}
    rows = torch.tensor([their_joint[name] for name in go2.JOINT_NAMES])  # their action index of each tree joint

    encoder_w = [w.clone() for w in encoder.weights]
    encoder_w[0] = _fold_observation(encoder.weights[0], slice(None), position, factor, steps,
                                     convention.history_oldest_first)
    actor_w, actor_b = [w.clone() for w in actor.weights], [b.clone() for b in actor.biases]
    obs_columns = slice(latent, None) if convention.actor_input == ("latent", "obs") else slice(0, OBS_DIM)
    latent_columns = slice(0, latent) if convention.actor_input == ("latent", "obs") else slice(OBS_DIM, None)
    actor_w[0] = torch.cat((_fold_observation(actor.weights[0], obs_columns, position, factor, 1, True),
                            actor.weights[0][:, latent_columns]), dim=1)  # ours: [o_t, z]
    actor_w[-1], actor_b[-1] = actor_w[-1][rows], actor_b[-1][rows]
    with torch.no_grad():
        for module, weights, biases in ((policy.inference_encoder(), encoder_w, encoder.biases),
                                        (policy.actor, actor_w, actor_b)):
            linears = [m for m in module if isinstance(m, nn.Linear)]
            for layer, w, b in zip(linears, weights, biases):
                layer.weight.copy_(w)
                layer.bias.copy_(b)

    files = {"policy": Path(policy_path), "encoder": Path(encoder_path)}
    imported = {
        "format": "legged-gym",
        "convention": convention.name,
        "convention_source": convention.source,
        "files": {k: {"name": p.name, "sha256": hashlib.sha256(p.read_bytes()).hexdigest()} for k, p in files.items()},
        "action_std": float(action_std),
        "train_flags": f"--algo {convention.algo} --control {convention.control} "
                       f"--randomization {convention.randomization}",
    }
    return {
        "iteration": 0,
        "config": to_json(cfg),
        "algorithm": alg.state_dict(),
        "imported": json.dumps(imported, sort_keys=True),
    }

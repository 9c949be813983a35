"""Importing a legged_gym-style SLR policy (two traced MLPs) as a training checkpoint.

The pair here is synthetic (random weights, the released shapes at smaller widths). The
reference applies it by hand the way the released code does (``compute_observations``,
``ActorCriticSLR.extract/encode``, ``reindex``): a 45-value observation in the Unitree SDK joint
order (FR, FL, RR, RL), the history oldest first with o_t last, the actor reading [z, o_t], the
actions in SDK order; it is built from the env's physical quantities, not from our observation.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from slr_warp.cli import evaluate as eval_cli
from slr_warp.cli import train as train_cli
from slr_warp.envs.config import CONTROLS, go2_env, go2_eval_env
from slr_warp.envs.go2_env import Go2Env
from slr_warp.evaluation.loading import load_policy
from slr_warp.legged_gym import SLR_GO2_RELEASED, LeggedGymImportError, import_legged_gym
from slr_warp.runners import checkpoint as ckpt
from slr_warp.runners.config import WEIGHTS_START_WARMUP

SDK_ORDER = ["FR_hip_joint", "FR_thigh_joint", "FR_calf_joint", "FL_hip_joint", "FL_thigh_joint", "FL_calf_joint",
             "RR_hip_joint", "RR_thigh_joint", "RR_calf_joint", "RL_hip_joint", "RL_thigh_joint", "RL_calf_joint"]
TREE_ORDER = [f"{leg}_{part}_joint" for leg in ("FL", "FR", "RL", "RR") for part in ("hip", "thigh", "calf")]
DEFAULT = {"hip": {"F": 0.1, "R": 0.1}, "thigh": {"F": 0.8, "R": 1.0}, "calf": {"F": -1.5, "R": -1.5}}
LATENT = 6


def _default(name: str) -> float:
    leg, part = name.split("_")[0], name.split("_")[1]
    value = DEFAULT[part][leg[0]]
    return -value if part == "hip" and leg[1] == "R" else value


def _mlp(sizes: list[int], seed: int) -> nn.Sequential:
    torch.manual_seed(seed)
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ELU())
    return nn.Sequential(*layers)


@pytest.fixture(scope="module")
def pair(tmp_path_factory) -> tuple[Path, Path, nn.Module, nn.Module]:
    folder = tmp_path_factory.mktemp("released")
    actor, encoder = _mlp([LATENT + 45, 32, 16, 12], 3), _mlp([450, 24, 12, LATENT], 4)
    with torch.no_grad():
        actor[-1].weight.mul_(0.3)  # small actions: the robot stays on its feet for the test's steps
    paths = folder / "policy.jit", folder / "encoder.jit"
    torch.jit.trace(actor, torch.randn(1, LATENT + 45)).save(str(paths[0]))
    torch.jit.trace(encoder, torch.randn(1, 450)).save(str(paths[1]))
    return paths[0], paths[1], actor, encoder


@pytest.fixture(scope="module")
def imported(pair, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("imported") / "released.pt"
    assert eval_cli.main(["import", "legged-gym", str(pair[0]), str(pair[1]), "--out", str(out),
                          "--action-std", "0.4"]) == 0
    return out


def _released_observation(env: Go2Env, last_action_sdk: torch.Tensor) -> torch.Tensor:
    """The released code's o_t without its base linear velocity, from the env's physical state."""
    tree = {name: i for i, name in enumerate(TREE_ORDER)}
    sdk = [tree[name] for name in SDK_ORDER]
    joint_pos = torch.from_numpy(env.kinematics.joint_pos.numpy())
    joint_vel = torch.from_numpy(env.kinematics.joint_vel.numpy())
    default = torch.tensor([_default(name) for name in TREE_ORDER])
    gravity = torch.from_numpy(env.projected_gravity.numpy())
    return torch.cat((
        env.base_ang_vel_t * 0.25,
        gravity,
        env.commands_t * torch.tensor([2.0, 2.0, 0.25]),
        (joint_pos - default)[:, sdk],
        joint_vel[:, sdk] * 0.05,
        last_action_sdk,
    ), dim=1)


def test_imported_policy_in_the_env_acts_as_the_pair_applied_by_hand(pair, imported):
    _, _, actor, encoder = pair
    policy, cfg = load_policy(imported)
    assert cfg.algorithm.method == "slr" and cfg.env.kp == 40.0 and cfg.env.action_filter == 0.2
    assert tuple(cfg.algorithm.network.encoder_hidden_dims) == (24, 12)
    assert tuple(cfg.algorithm.network.actor_hidden_dims) == (32, 16)
    assert cfg.algorithm.network.latent_dim == LATENT
    np.testing.assert_allclose(policy.action_std.detach(), 0.4, rtol=1e-6)

    env_cfg = go2_eval_env(go2_env(num_envs=2, seed=3))
    for name, value in CONTROLS["released"].items():
        setattr(env_cfg, name, value)
    env = Go2Env(env_cfg, device="cpu")
    env.reset()
    tree = {name: i for i, name in enumerate(TREE_ORDER)}
    to_tree = [SDK_ORDER.index(name) for name in TREE_ORDER]
    last_sdk = torch.zeros(2, 12)
    history: list[torch.Tensor] = []
    worst = 0.0
    for step in range(12):
        o = _released_observation(env, last_sdk)
        history = [o] * 10 if step == 0 else history[1:] + [o]
        with torch.no_grad():
            z = encoder(torch.stack(history, dim=1).reshape(2, -1))
            reference_sdk = actor(torch.cat((z, o), dim=1))
            ours = policy.act_inference(env.obs_t, env.history_t)
        worst = max(worst, float((ours - reference_sdk[:, to_tree]).abs().max()))
        env.step(ours)
        last_sdk = reference_sdk
    assert worst < 1e-4, worst
    assert env.done_t.sum() == 0  # the comparison ran over one episode (no reset refilled the history)
    assert tree["FR_hip_joint"] == 3  # the two orders differ where the test needs them to


def test_checkpoint_is_a_start_from_weights(imported):
    state = ckpt.read(imported)
    assert state["iteration"] == 0 and ckpt.starts_from_weights(state)
    info = json.loads(state["imported"])
    assert info["convention"] == SLR_GO2_RELEASED.name and len(info["files"]["policy"]["sha256"]) == 64
    assert info["train_flags"] == "--algo slr-released --control released --randomization released"


def test_training_starts_from_the_imported_weights(imported, tmp_path, capsys):
    base = ["--device", "cpu", "--num-envs", "4", "--terrain", "plane", "--max-iterations", "1",
            "--resume", str(imported)]
    run = tmp_path / "run"
    assert train_cli.main(base + ["--log-dir", str(tmp_path / "refused")]) == 2
    err = capsys.readouterr().err
    assert "env.action_filter: 0.2 != 0.0" in err and "--algo slr-released --control released" in err
    assert not (tmp_path / "refused").exists()
    flags = ["--algo", "slr-released", "--control", "released", "--randomization", "released",
             "--set", "algorithm.network.actor_hidden_dims=32,16", "algorithm.network.encoder_hidden_dims=24,12",
             f"algorithm.network.latent_dim={LATENT}"]
    assert train_cli.main(base + flags + ["--log-dir", str(run)]) == 0
    saved = json.loads((run / "config.json").read_text())
    assert saved["runner"]["init_weights"] == str(imported.resolve())
    assert saved["runner"]["critic_warmup_iterations"] == WEIGHTS_START_WARMUP  # a fresh critic warms up unasked
    state = ckpt.read(run / "model_1.pt")
    assert state["iteration"] == 1 and "env" in state
    base[base.index("--max-iterations") + 1] = "2"
    base[base.index("--resume") + 1] = str(run / "model_1.pt")
    assert train_cli.main(base + flags) == 0  # an ordinary resume of the new run keeps the record of its start
    resumed = json.loads((run / "config.json").read_text())["runner"]
    assert resumed["init_weights"] == str(imported.resolve()) and resumed["critic_warmup_iterations"] == WEIGHTS_START_WARMUP
    start = ckpt.read(imported)["algorithm"]["model"]
    moved = max(float((state["algorithm"]["model"][k] - v).abs().max()) for k, v in start.items())
    assert 0.0 < moved < 0.5  # one update away from the imported weights, not from a fresh draw


def test_bad_pairs_are_refused_in_one_line(pair, tmp_path, capsys):
    policy, encoder = str(pair[0]), str(pair[1])
    out = str(tmp_path / "x.pt")
    assert eval_cli.main(["import", "legged-gym", encoder, policy, "--out", out]) == 2
    err = capsys.readouterr().err
    assert f"reads {LATENT + 45} values" in err and err.count("\n") == 1
    assert eval_cli.main(["import", "legged-gym", policy, encoder, "--out", str(tmp_path / "x.onnx")]) == 2
    assert "ending in .pt" in capsys.readouterr().err
    assert eval_cli.main(["import", "legged-gym", policy, encoder, "--out", out, "--action-std", "0"]) == 2
    assert "--action-std must be > 0" in capsys.readouterr().err
    assert not Path(out).exists()
    wide = _mlp([450, 8, LATENT + 1], 5)
    torch.jit.trace(wide, torch.randn(1, 450)).save(str(tmp_path / "enc7.jit"))
    with pytest.raises(LeggedGymImportError, match=f"maps {LATENT + 45} -> 12 values; an SLR actor over this "
                                                   f"encoder maps {LATENT + 1} \\+ 45"):
        import_legged_gym(policy, tmp_path / "enc7.jit")

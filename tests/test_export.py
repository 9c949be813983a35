"""Export: ONNX, TorchScript and PyTorch agree; metadata; only proprioception goes in."""

import json

import numpy as np
import pytest
import torch

from slr_warp.algorithms.config import NetworkConfig
from slr_warp.algorithms.networks import ActorCritic
from slr_warp.envs.config import go2_env
from slr_warp.envs.observations import observation_scales
from slr_warp.evaluation.loading import EvaluationError
from slr_warp.export import DeployablePolicy, export_policy, policy_metadata
from slr_warp.robots import go2
from tiny_configs import slr_policy

ort = pytest.importorskip("onnxruntime")
pytestmark = [
    pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning"),
    pytest.mark.filterwarnings("ignore:`torch.jit.save` is deprecated:DeprecationWarning"),
]

SMALL = NetworkConfig(
    actor_hidden_dims=(32, 16),
    critic_hidden_dims=(16,),
    encoder_hidden_dims=(32,),
    transition_hidden_dims=(16,),
    latent_dim=8,
)
H, O, A = 10, 45, 12


def _policy(method: str) -> torch.nn.Module:
    torch.manual_seed(0)
    if method == "slr":
        return slr_policy(O, A, H, SMALL)
    return ActorCritic(O, A, SMALL)


def _history(batch: int, seed: int = 1) -> torch.Tensor:
    return torch.randn(batch, H, O, generator=torch.Generator().manual_seed(seed))


def _onnx(path, history: torch.Tensor) -> np.ndarray:
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(None, {"obs_history": history.numpy()})[0]


@pytest.fixture(scope="module", params=["slr", "ppo"])
def exported(request, tmp_path_factory):
    policy = _policy(request.param)
    paths = export_policy(policy, go2_env(num_envs=1), tmp_path_factory.mktemp(request.param))
    return request.param, policy, paths


@pytest.mark.parametrize("batch", [1, 7])
def test_onnx_torchscript_and_pytorch_agree(exported, batch):
    method, policy, paths = exported
    history = _history(batch)
    with torch.no_grad():
        reference = DeployablePolicy.from_env_config(policy, go2_env(num_envs=1))(history).numpy()
        scripted = torch.jit.load(str(paths["torchscript"]))(history).numpy()
    assert reference.shape == (batch, A)
    np.testing.assert_allclose(scripted, reference, atol=1e-5)
    np.testing.assert_allclose(_onnx(paths["onnx"], history), reference, atol=1e-5)


def test_targets_are_default_plus_scale_times_mean(exported):
    method, policy, paths = exported
    history = _history(5, seed=2)
    with torch.no_grad():
        mean = policy.act_inference(history[:, -1], history)
        scripted = torch.jit.load(str(paths["torchscript"]))(history)
    cfg = go2_env(num_envs=1)
    default = torch.tensor(np.array(go2.DEFAULT_JOINT_POS))
    expected = default + cfg.action_scale * mean.clamp(-cfg.action_clip, cfg.action_clip)
    torch.testing.assert_close(scripted, expected, atol=1e-5, rtol=0)


def test_clip_and_raw_actions():
    policy = _policy("slr")
    history = _history(4, seed=3)
    with torch.no_grad():
        mean = policy.act_inference(history[:, -1], history)
        clipped = DeployablePolicy(policy, torch.zeros(A), 0.5, 0.01, H)(history)
        raw = DeployablePolicy(policy, go2.DEFAULT_JOINT_POS, 0.25, 100.0, H, raw_actions=True)(history)
    torch.testing.assert_close(clipped, 0.5 * mean.clamp(-0.01, 0.01))
    torch.testing.assert_close(raw, mean)


def test_released_control_export_filters_with_the_history_and_loads_back(tmp_path):
    import dataclasses

    from slr_warp.envs.config import CONTROLS
    from slr_warp.evaluation.loading import load_actor

    cfg = dataclasses.replace(go2_env(num_envs=1), **CONTROLS["released"])
    policy = _policy("slr")
    paths = export_policy(policy, cfg, tmp_path)
    # written through temporary files that are renamed into place: only the three remain
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.json", "policy.onnx", "policy.pt"]
    history = _history(6, seed=4) * 3.0
    with torch.no_grad():
        mean = policy.act_inference(history[:, -1], history)
        scripted = torch.jit.load(str(paths["torchscript"]))(history)
    previous = history[:, -1, O - A:]  # o_t's last-action block is a_(t-1)
    scale = torch.tensor([0.125, 0.25, 0.25] * 4)
    default = torch.tensor(np.array(go2.DEFAULT_JOINT_POS))
    torch.testing.assert_close(scripted, default + scale * (0.8 * mean + 0.2 * previous), atol=1e-5, rtol=0)
    np.testing.assert_allclose(_onnx(paths["onnx"], history), scripted.numpy(), atol=1e-5)
    meta = json.loads(paths["metadata"].read_text())
    assert meta["joint_action_scale"] == [0.125, 0.25, 0.25] * 4 and meta["action_filter"] == 0.2
    assert meta["kp"] == [40.0] * 12 and meta["kd"] == [1.0] * 12
    loaded = load_actor(paths["torchscript"])  # inverts the targets back to the env's actions
    assert (loaded.env_cfg.kp, loaded.env_cfg.kd) == (40.0, 1.0)
    assert (loaded.env_cfg.hip_action_scale, loaded.env_cfg.action_filter) == (0.5, 0.2)
    with torch.no_grad():
        torch.testing.assert_close(loaded.act(history[:, -1], history), mean, atol=1e-4, rtol=0)


def test_format_1_metadata_without_the_control_keys_still_loads(exported, tmp_path):
    from slr_warp.evaluation.loading import load_actor

    method, policy, paths = exported
    meta = json.loads(paths["metadata"].read_text())
    for key in ("joint_action_scale", "hip_action_scale", "action_filter"):
        del meta[key]
    meta["format_version"] = 1
    old = tmp_path / "old.pt"
    scripted = torch.jit.load(str(paths["torchscript"]))
    torch.jit.save(scripted, str(old), _extra_files={"metadata.json": json.dumps(meta)})
    loaded = load_actor(old)
    assert (loaded.env_cfg.hip_action_scale, loaded.env_cfg.action_filter) == (1.0, 0.0)
    history = _history(3, seed=5)
    with torch.no_grad():
        torch.testing.assert_close(loaded.act(history[:, -1], history), policy.act_inference(history[:, -1], history),
                                   atol=1e-4, rtol=0)
    meta["action_filter"] = 1.0
    torch.jit.save(scripted, str(old), _extra_files={"metadata.json": json.dumps(meta)})
    with pytest.raises(EvaluationError, match="action_filter"):
        load_actor(old)


def test_raw_action_export_names_its_output(tmp_path):
    paths = export_policy(_policy("ppo"), go2_env(num_envs=1), tmp_path, name="raw", raw_actions=True)
    session = ort.InferenceSession(str(paths["onnx"]), providers=["CPUExecutionProvider"])
    assert [o.name for o in session.get_outputs()] == ["actions"]
    assert json.loads(paths["metadata"].read_text())["output"]["name"] == "actions"


def test_onnx_graph_reads_only_the_history(exported):
    _, _, paths = exported
    session = ort.InferenceSession(str(paths["onnx"]), providers=["CPUExecutionProvider"])
    inputs = session.get_inputs()
    assert len(inputs) == 1
    assert inputs[0].name == "obs_history"
    assert inputs[0].shape == ["batch", H, O]
    assert inputs[0].type == "tensor(float)"
    outputs = session.get_outputs()
    assert [(o.name, o.shape) for o in outputs] == [("joint_targets", ["batch", A])]


def test_module_holds_no_critic_or_transition(exported):
    method, policy, _ = exported
    module = DeployablePolicy.from_env_config(policy, go2_env(num_envs=1))
    names = {name.split(".")[0] for name, _ in module.named_parameters()}
    assert names == ({"actor", "encoder"} if method == "slr" else {"actor"})
    exported_count = sum(p.numel() for p in module.parameters())
    expected = sum(p.numel() for p in policy.actor.parameters())
    if method == "slr":
        expected += sum(p.numel() for p in policy.blocks["slr"].encoder.parameters())
    assert exported_count == expected


def test_export_leaves_the_policy_alone(tmp_path):
    policy = _policy("slr").train()
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    export_policy(policy, go2_env(num_envs=1), tmp_path)
    assert policy.training
    assert all(p.requires_grad for p in policy.parameters())
    for key, value in policy.state_dict().items():
        assert torch.equal(value, before[key])


def test_metadata(exported):
    method, _, paths = exported
    meta = json.loads(paths["metadata"].read_text())
    cfg = go2_env(num_envs=1)
    assert meta["method"] == method
    assert meta["joint_names"] == list(go2.JOINT_NAMES)
    assert meta["sdk_joint_names"] == list(go2.SDK_JOINT_NAMES)
    sdk_from_tree, tree_from_sdk = np.array(meta["sdk_from_tree"]), np.array(meta["tree_from_sdk"])
    assert sorted(sdk_from_tree) == list(range(12))
    np.testing.assert_array_equal(sdk_from_tree[tree_from_sdk], np.arange(12))
    np.testing.assert_array_equal(tree_from_sdk[sdk_from_tree], np.arange(12))
    names = np.array(meta["joint_names"])
    assert list(names[sdk_from_tree]) == meta["sdk_joint_names"]
    assert meta["default_joint_pos"] == [0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 1.0, -1.5, -0.1, 1.0, -1.5]
    assert meta["history_length"] == H and meta["observation_dim"] == O
    assert meta["action_scale"] == cfg.action_scale and meta["action_clip"] == cfg.action_clip
    assert meta["joint_action_scale"] == [0.25] * 12 and meta["action_filter"] == 0.0
    assert meta["hip_action_scale"] == 1.0 and meta["format_version"] == 2
    assert meta["kp"] == [cfg.kp] * 12 and meta["kd"] == [cfg.kd] * 12
    assert meta["effort_limit"] == [23.7, 23.7, 45.43] * 4
    assert meta["control_rate_hz"] == pytest.approx(50.0)
    assert meta["sim_dt"] == cfg.sim_dt and meta["decimation"] == cfg.decimation
    assert meta["input"]["name"] == "obs_history" and meta["input"]["shape"] == ["batch", H, O]
    assert "sdk_from_tree" in meta["index_maps_usage"]


def test_observation_layout_tiles_the_observation(exported):
    _, _, paths = exported
    meta = json.loads(paths["metadata"].read_text())
    layout = meta["observation_layout"]
    assert [b["name"] for b in layout] == [
        "base_ang_vel", "projected_gravity", "commands", "joint_pos", "joint_vel", "last_action"
    ]
    assert layout[0]["start"] == 0 and layout[-1]["stop"] == O
    assert all(a["stop"] == b["start"] for a, b in zip(layout, layout[1:]))
    scales, _ = observation_scales(go2_env(num_envs=1))
    np.testing.assert_allclose(meta["observation_scales"], scales)
    assert layout[2]["scale"] == [2.0, 2.0, 0.25]
    assert layout[4]["scale"] == [0.05] * 12


def test_torchscript_carries_the_metadata(exported):
    _, _, paths = exported
    extra = {"metadata.json": ""}
    torch.jit.load(str(paths["torchscript"]), _extra_files=extra)
    assert json.loads(extra["metadata.json"]) == json.loads(paths["metadata"].read_text())


def test_history_length_must_match_the_encoder():
    with pytest.raises(ValueError, match="encoder reads 10"):
        DeployablePolicy(_policy("slr"), go2.DEFAULT_JOINT_POS, 0.25, 100.0, history_length=5)


def test_metadata_is_a_pure_function(tmp_path):
    policy, cfg = _policy("slr"), go2_env(num_envs=1)
    module = DeployablePolicy.from_env_config(policy, cfg)
    assert policy_metadata(module, cfg) == policy_metadata(module, cfg)
    a = export_policy(policy, cfg, tmp_path / "a")
    b = export_policy(policy, cfg, tmp_path / "b")
    assert a["metadata"].read_text() == b["metadata"].read_text()

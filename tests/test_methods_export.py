"""Every deployable method exports to one proprioceptive input and cannot see privileged state."""

import dataclasses
import inspect
import json

import numpy as np
import pytest
import torch

from slr_warp.algorithms.config import ExplicitConfig, HIMConfig, ImplicitConfig, NetworkConfig
from slr_warp.algorithms.factory import build_algorithm_and_spec
from slr_warp.algorithms.shapes import EnvShapes
from slr_warp.envs.config import go2_env
from slr_warp.export import DeployablePolicy, export_policy
from slr_warp.runners.config import ALGORITHMS

ort = pytest.importorskip("onnxruntime")
pytestmark = pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning")

H, O, A = 10, 45, 12
SHAPES = EnvShapes(O, A, H, privileged_dim=10, height_scan_dim=187)
SMALL = NetworkConfig(
    actor_hidden_dims=(32, 16), critic_hidden_dims=(16,), encoder_hidden_dims=(32,),
    transition_hidden_dims=(16,), latent_dim=8,
)


def small_policy(algo: str):
    torch.manual_seed(0)
    cfg = dataclasses.replace(
        ALGORITHMS[algo](),
        network=SMALL,
        explicit=ExplicitConfig(hidden_dims=(32,)),
        implicit=ImplicitConfig(teacher_hidden_dims=(16,), student_hidden_dims=(32,)),
        him=HIMConfig(encoder_hidden_dims=(32,), target_hidden_dims=(16,)),
    )
    ppo, spec = build_algorithm_and_spec(cfg, SHAPES)
    return cfg, ppo.policy.eval(), spec


def extras_for(spec, batch, seed):
    g = torch.Generator().manual_seed(seed)
    return {
        name: torch.ones(batch) if name == "privileged_valid" else 3.0 * torch.randn(batch, *shape, generator=g)
        for name, shape in spec.extra_fields.items()
    }


@pytest.fixture(scope="module", params=sorted(ALGORITHMS))
def exported(request, tmp_path_factory):
    cfg, policy, spec = small_policy(request.param)
    paths = export_policy(policy, go2_env(num_envs=1), tmp_path_factory.mktemp(request.param))
    return request.param, cfg, policy, spec, paths


def test_one_proprioceptive_input(exported):
    algo, cfg, policy, _, paths = exported
    module = DeployablePolicy.from_env_config(policy, go2_env(num_envs=1))
    assert list(inspect.signature(module.forward).parameters) == ["obs_history"]
    session = ort.InferenceSession(str(paths["onnx"]), providers=["CPUExecutionProvider"])
    inputs = session.get_inputs()
    assert [(i.name, i.shape) for i in inputs] == [("obs_history", ["batch", H, O])]
    meta = json.loads(paths["metadata"].read_text())
    assert meta["method"] == cfg.method
    assert meta["input"]["shape"] == ["batch", H, O]


def test_exported_graph_matches_the_deployed_path(exported):
    _, _, policy, _, paths = exported
    history = torch.randn(5, H, O, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        mean = policy.act_inference(history[:, -1], history)
        raw = DeployablePolicy.from_env_config(policy, go2_env(num_envs=1), raw_actions=True)(history)
        targets = DeployablePolicy.from_env_config(policy, go2_env(num_envs=1))(history)
        scripted = torch.jit.load(str(paths["torchscript"]))(history)
    torch.testing.assert_close(raw, mean)
    torch.testing.assert_close(scripted, targets, atol=1e-5, rtol=0)
    session = ort.InferenceSession(str(paths["onnx"]), providers=["CPUExecutionProvider"])
    np.testing.assert_allclose(session.run(None, {"obs_history": history.numpy()})[0], targets.numpy(), atol=1e-5)


def test_exported_modules_hold_nothing_privileged(exported):
    algo, _, policy, _, _ = exported
    module = DeployablePolicy.from_env_config(policy, go2_env(num_envs=1))
    names = {name for name, _ in module.named_parameters()}
    assert {n.split(".")[0] for n in names} <= {"actor", "encoder"}
    for banned in ("critic", "teacher", "target", "prototypes", "transition", "log_std"):
        assert not any(banned in n for n in names), banned
    assert module.actor[0].in_features == policy.actor[0].in_features
    if module.encoder is not None:
        first = next(m for m in module.encoder.modules() if isinstance(m, torch.nn.Linear))
        assert first.in_features == H * O  # the encoder reads the history and nothing else


def test_output_does_not_change_with_privileged_state(exported):
    algo, _, policy, spec, _ = exported
    history = torch.randn(4, H, O, generator=torch.Generator().manual_seed(4))
    obs = history[:, -1]
    module = DeployablePolicy.from_env_config(policy, go2_env(num_envs=1), raw_actions=True)
    with torch.no_grad():
        deployed = module(history)
        training = []
        for seed in (5, 6):
            extras = extras_for(spec, 4, seed)
            training.append(policy.evaluate(obs, history, torch.zeros(4, A), extras).mean)
            torch.testing.assert_close(module(history), deployed)
            torch.testing.assert_close(policy.act_inference(obs, history), deployed)
    if algo in ("implicit", "slr_implicit"):  # the teacher reads e_t in training, the export cannot
        assert not torch.allclose(training[0], training[1])
    else:
        torch.testing.assert_close(training[0], training[1])

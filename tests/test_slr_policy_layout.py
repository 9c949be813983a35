"""SLR is one policy class (a LatentActorCritic over SLR's latent block): checkpoints saved by the
former SLR actor-critic, whose parameters were named ``encoder.*`` and ``transition.*``, still load.

``data/slr_policy_layout_1.pt`` is a 1-iteration run (2 envs, plane, small networks) written by that
class, and ``data/slr_policy_layout_1_probe.pt`` its actions and values on fixed inputs.
"""

from pathlib import Path

import json

import torch

from slr_warp.evaluation.loading import load_policy
from slr_warp.envs.factory import make_env
from slr_warp.runners import checkpoint as ckpt
from slr_warp.runners.config import from_dict
from slr_warp.runners.on_policy_runner import OnPolicyRunner

DATA = Path(__file__).with_name("data")
OLD = DATA / "slr_policy_layout_1.pt"


def test_an_old_checkpoint_evaluates_as_it_did():
    policy, _ = load_policy(OLD)
    probe = torch.load(DATA / "slr_policy_layout_1_probe.pt", weights_only=True)
    with torch.no_grad():
        torch.testing.assert_close(policy.act_inference(probe["obs"], probe["history"]), probe["actions"])
        torch.testing.assert_close(policy.value(probe["obs"], probe["history"]), probe["values"])


def test_an_old_checkpoint_resumes_with_its_optimiser_state_on_the_right_parameters(tmp_path):
    state = ckpt.read(OLD)
    old_names = list(state["algorithm"]["model"])
    assert "encoder.0.weight" in old_names and "transition.0.weight" in old_names
    cfg = from_dict(json.loads(state["config"]))
    runner = OnPolicyRunner(make_env(cfg, "cpu"), cfg, tmp_path / "run")
    runner.load(OLD)
    assert runner.iteration == 1
    # the optimiser keeps its state by parameter position: today's order is the saved one
    assert [n.replace("blocks.slr.", "") for n, _ in runner.alg.policy.named_parameters()] == old_names
    saved_moments = state["algorithm"]["optimizer"]["state"]
    for name, param in runner.alg.policy.named_parameters():
        old = name.replace("blocks.slr.", "")
        torch.testing.assert_close(param.detach(), state["algorithm"]["model"][old], rtol=0, atol=0)
        moments = runner.alg.optimizer.state[param]
        torch.testing.assert_close(moments["exp_avg"], saved_moments[old_names.index(old)]["exp_avg"], rtol=0, atol=0)
    runner.learn(1)  # trains on, and saves under today's names
    saved = ckpt.read(tmp_path / "run" / "model_2.pt")["algorithm"]["model"]
    assert "blocks.slr.encoder.0.weight" in saved and "encoder.0.weight" not in saved

"""Run by ``torchrun --nproc_per_node 2`` from test_distributed.py: one tiny training iteration."""

import json
import sys

import torch
import torch.distributed as dist

from slr_warp.envs.factory import make_env
from slr_warp.runners import distributed as dist_mod
from slr_warp.runners.config import train_config
from slr_warp.runners.on_policy_runner import OnPolicyRunner


def gathered(tensor: torch.Tensor) -> list[torch.Tensor]:
    out = [torch.zeros_like(tensor) for _ in range(dist.get_world_size())]
    dist.all_gather(out, tensor)
    return out


def main(log_dir: str, result_path: str) -> None:
    distributed, device = dist_mod.from_environment("cpu")
    cfg = train_config("slr", num_envs=2, seed=3, terrain="plane")
    cfg.algorithm.ppo.num_steps_per_env = 8
    torch.manual_seed(cfg.seed + distributed.rank)
    env = make_env(cfg, device, seed_offset=distributed.rank)
    runner = OnPolicyRunner(env, cfg, log_dir, distributed=distributed)
    params = lambda: torch.cat([p.detach().reshape(-1) for p in runner.alg.policy.parameters()])  # noqa: E731
    start = gathered(params())
    env_obs = gathered(env.obs_t.clone())
    runner.learn(1)
    after = gathered(params())
    if distributed.is_main:
        result = {
            "start_equal": bool(torch.equal(start[0], start[1])),
            "after_equal": bool(torch.allclose(after[0], after[1], atol=1e-6, rtol=0)),
            "changed": bool(not torch.allclose(start[0], after[0])),
            "obs_differ": bool(not torch.allclose(env_obs[0], env_obs[1])),
            "world_size": distributed.world_size,
        }
        with open(result_path, "w") as f:
            json.dump(result, f)
        runner.writer.close()
    distributed.exit(0)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])

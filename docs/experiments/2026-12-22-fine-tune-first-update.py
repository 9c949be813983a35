"""How far one PPO + SLR update moves the imported authors' policy, part by part.

For each variant: a run starts from the imported checkpoint (512 envs, rough, released control and
randomisation, as ``train_slr.py --resume released.pt --algo slr-released --control released
--randomization released``), optionally warms its critic up, collects one rollout and takes one
update. Printed: the KL between the deployed action distributions before and after that update on
the rollout's own observations (mean over samples), the mean |change| of the deterministic action,
the relative change of the latent z, the update's own mean KL over its minibatches and the learning
rate it ends at. Used by ``2026-12-22-fine-tune-authors-policy.md``:

    python docs/experiments/2026-12-22-fine-tune-first-update.py released.pt
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch

from slr_warp.algorithms.ppo import gaussian_kl
from slr_warp.envs.factory import make_env
from slr_warp.runners.config import build_config
from slr_warp.runners.on_policy_runner import OnPolicyRunner

# name -> (--set items, iterations of critic warm-up, modules kept fixed in the measured update)
VARIANTS = {
    "as a new user would (no warm-up)": ([], 0, ()),
    "actor and std only": ([], 0, ("blocks",)),
    "encoder and transition only": ([], 0, ("actor", "log_std")),
    "no triplet loss (slr.coef=0)": (["algorithm.slr.coef=0"], 0, ()),
    "warm-up 10, then the adaptive rate kept at 1e-3": ([], 10, ()),
    "warm-up 10, then from lr_min (the default)": ([], 10, ()),
}


def measure(checkpoint: str, name: str, num_envs: int, seed: int) -> dict[str, float]:
    items, warmup, fixed = VARIANTS[name]
    cfg = build_config("slr-released", num_envs=num_envs, seed=seed, terrain="rough", randomization="released",
                       control="released", overrides=[*items, f"runner.critic_warmup_iterations={warmup}"])
    torch.manual_seed(cfg.seed)
    runner = OnPolicyRunner(make_env(cfg, "cpu"), cfg, Path(tempfile.mkdtemp()) / "run")
    runner.load(checkpoint)
    if warmup:
        runner.learn(warmup)
    policy = runner.alg.policy
    for prefix, param in policy.named_parameters():
        if prefix.startswith(fixed):
            param.requires_grad_(False)  # no gradient: Adam leaves it where it is
    runner.collect()
    if name.endswith("kept at 1e-3"):
        runner.iteration = warmup + 1  # past the point where the rate restarts from lr_min
        runner.alg.learning_rate = cfg.algorithm.ppo.learning_rate
    obs, history = runner.storage.obs.flatten(0, 1), runner.storage.history.flatten(0, 1)
    with torch.no_grad():
        mean0, z0, std0 = policy.act_inference(obs, history), policy.encode(history), policy.action_std.clone()
    losses = runner.update()
    with torch.no_grad():
        mean1, z1, std1 = policy.act_inference(obs, history), policy.encode(history), policy.action_std
        kl = gaussian_kl(mean0, std0.expand_as(mean0), mean1, std1.expand_as(mean1)).mean()
    return {"kl": float(kl), "action_change": float((mean1 - mean0).abs().mean()),
            "z_change": float((z1 - z0).norm(dim=-1).mean() / z0.norm(dim=-1).mean()),
            "update_kl": float(losses.get("kl", float("nan"))), "lr_after": float(losses["lr"])}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("checkpoint", help="the imported authors' policy (slr-eval import legged-gym)")
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--variant", action="append", choices=list(VARIANTS), default=None)
    args = p.parse_args()
    print("| variant | KL(before, after) | mean abs action change | z change | update's KL | lr after |")
    print("|---|---|---|---|---|---|")
    for name in args.variant or VARIANTS:
        m = measure(args.checkpoint, name, args.num_envs, args.seed)
        print(f"| {name} | {m['kl']:.3f} | {m['action_change']:.3f} | {m['z_change']:.1%} | {m['update_kl']:.3f} | "
              f"{m['lr_after']:.1e} |", flush=True)


if __name__ == "__main__":
    main()

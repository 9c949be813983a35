"""``train_slr.py`` / ``slr-train``: train a Go2 locomotion policy (SLR by default)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from slr_warp.checks import unwritable
from slr_warp.envs.config import CONTROLS, RANDOMIZATIONS, SPAWNS, TERMINATIONS
from slr_warp.runners.config import ALGORITHMS, ConfigError, TrainConfig, build_config


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="train_slr.py",
        description="Train a Unitree Go2 walking policy with SLR (or a baseline) on Newton + Warp.",
        allow_abbrev=False,
    )
    p.add_argument("--num-envs", type=int, default=4096, help="parallel worlds (paper: 4096)")
    p.add_argument("--device", default="cuda", help="cpu, cuda or cuda:N (default: cuda)")
    p.add_argument("--max-iterations", type=int, default=None, help="PPO iterations to run (default: 6000)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--terrain", default="rough", help="plane, rough (default), flat, all-types, analysis, or a .usda/.usdc scene from slr-terrain")
    p.add_argument("--algo", default="slr", choices=sorted(ALGORITHMS), help="method (default: slr)")
    p.add_argument("--randomization", default="paper", choices=sorted(RANDOMIZATIONS),
                   help="domain randomisation: paper (table A2, default), released (the released code's "
                   "milder ranges) or none")
    p.add_argument("--control", default="paper", choices=sorted(CONTROLS),
                   help="joint control: paper (Kp 20, Kd 0.5, default) or released (the released code's Kp 40, "
                   "Kd 1.0, hip actions x0.5, target from 0.8 a_t + 0.2 a_t-1)")
    p.add_argument("--termination", default="paper", choices=sorted(TERMINATIONS),
                   help="when episodes end early: paper (default: trunk contact, or a tilt past 1 rad) or released "
                   "(the released code's: time-out only)")
    p.add_argument("--spawn", default="paper", choices=sorted(SPAWNS),
                   help="initial base pose at reset: paper (default: upright, uniform yaw) or released (the released "
                   "code's: any orientation, 0-0.2 m higher; needs --termination released)")
    p.add_argument("--kp", type=float, default=None, help="joint PD stiffness in N m/rad (overrides --control)")
    p.add_argument("--kd", type=float, default=None, help="joint PD damping in N m s/rad (overrides --control)")
    p.add_argument("--non-colliding", nargs="+", default=[], metavar="GEOM",
                   help="leg geoms that collide with nothing (hips, thighs, calves or geom names of "
                   "assets/go2/go2.xml); default: every geom collides, as in the paper")
    p.add_argument("--set", dest="overrides", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                   help="change config fields by their config.json keys, after the presets above, e.g. "
                   "--set env.randomization.restitution=false env.randomization.friction_range=0.2,1.25")
    p.add_argument("--log-dir", default=None, help="run directory (default: runs/<algo>_<time>)")
    p.add_argument("--resume", default=None, help="checkpoint (model_N.pt) to continue from")
    p.add_argument("--save-interval", type=int, default=None, help="iterations between checkpoints (default 100)")
    p.add_argument("--capture-policy", action="store_true",
                   help="CUDA: replay the rollout's policy inference as a CUDA graph (experimental)")
    p.add_argument("--capture-update", action="store_true",
                   help="CUDA, one process: replay each PPO minibatch step as a CUDA graph (experimental)")
    p.add_argument("--verbose", action="store_true", help="keep Warp's start-up and kernel-loading messages")
    return p


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The run's configuration from parsed ``train_slr.py`` flags (:func:`build_config`); raises
    :class:`ConfigError` for a configuration that cannot run, before anything is built."""
    return build_config(args.algo, num_envs=args.num_envs, seed=args.seed, terrain=args.terrain,
                        randomization=args.randomization, control=args.control, termination=args.termination,
                        spawn=args.spawn, kp=args.kp, kd=args.kd, non_colliding=args.non_colliding,
                        overrides=args.overrides, max_iterations=args.max_iterations,
                        save_interval=args.save_interval, capture_policy=args.capture_policy,
                        capture_update=args.capture_update)


def memory_problem(cfg: TrainConfig, device: str) -> str | None:
    """Why ``cfg.env.num_envs`` cannot fit the device's memory (a lower-bound estimate), or None."""
    from slr_warp.runners.config import memory_estimate_bytes

    need = memory_estimate_bytes(cfg)
    if device.startswith("cuda"):
        import torch

        have, where = torch.cuda.get_device_properties(device).total_memory, f"the GPU's ({device})"
    else:
        import os

        have, where = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"), "this machine's"
    if need <= have:
        return None
    gib = 1024 ** 3
    return (f"--num-envs {cfg.env.num_envs} needs at least {need / gib:.0f} GiB (rollout storage and simulation "
            f"state), more than {where} {have / gib:.0f} GiB: lower --num-envs")


def _later_checkpoints(resume: Path, log_dir: Path) -> str | None:
    """Why resuming ``resume`` into ``log_dir`` would overwrite checkpoints of later iterations, or None."""
    from slr_warp.runners.checkpoint import checkpoints_by_iteration

    started = {path.name: it for it, path in checkpoints_by_iteration(resume.parent).items()}.get(resume.name)
    if started is None:
        return None
    later = [path for it, path in checkpoints_by_iteration(log_dir).items() if it > started]
    if not later:
        return None
    return (f"{log_dir} holds later checkpoints ({later[-1].name}): resuming {resume.name} there would overwrite "
            f"them; pass --log-dir NEW_FOLDER to branch off from {resume.name}, or --resume {later[-1]}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = config_from_args(args)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from slr_warp.envs.device import start_device

    device, problem = start_device(args.device, args.verbose)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    problem = memory_problem(cfg, device)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    if args.resume:
        log_dir = Path(args.log_dir) if args.log_dir else Path(args.resume).resolve().parent
        problem = _later_checkpoints(Path(args.resume), log_dir)
        if problem:
            print(f"error: {problem}", file=sys.stderr)
            return 2
    else:
        log_dir = Path(args.log_dir or f"runs/{args.algo}_{time.strftime('%Y%m%d_%H%M%S')}")
        held = sorted(log_dir.glob("model_*.pt")) if log_dir.is_dir() else []
        if held:
            print(f"error: --log-dir {log_dir} already holds a run's checkpoints ({held[0].name}, ...): pass "
                  f"--resume {log_dir}/model_N.pt to continue it, or another --log-dir for a new run", file=sys.stderr)
            return 2
    from slr_warp.runners import checkpoint as ckpt

    resumed = None
    if args.resume:  # a missing, foreign or mismatched checkpoint is refused before anything is built
        try:
            resumed = ckpt.read(Path(args.resume))
            ckpt.check_compatible(resumed, cfg)
        except ckpt.CheckpointError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    problem = unwritable(log_dir, keep=False)  # the runner makes the folder once training starts
    if problem:
        print(f"error: cannot write the run to '{log_dir}': {problem}", file=sys.stderr)
        return 2
    from slr_warp.envs.factory import TerrainSpecError, make_env
    from slr_warp.runners import distributed as dist_mod
    from slr_warp.runners.on_policy_runner import OnPolicyRunner

    distributed, device = dist_mod.from_environment(device)
    rank = distributed.rank if distributed is not None else 0
    import torch

    torch.manual_seed(cfg.seed + rank)  # parameters come from rank 0; actions differ per rank
    from slr_warp.envs.device import compile_notice

    try:
        with compile_notice():
            env = make_env(cfg, device, seed_offset=rank)
    except TerrainSpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("stopped while building the environment: nothing was written", file=sys.stderr)
        return 130
    runner = OnPolicyRunner(env, cfg, log_dir, distributed=distributed)
    if args.resume:
        try:
            runner.load(args.resume, resumed)
        except ckpt.CheckpointError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    remaining = cfg.runner.max_iterations - runner.iteration
    if remaining <= 0:
        print(f"nothing to do: the checkpoint is at iteration {runner.iteration} >= --max-iterations")
        return 0
    if runner.is_main:
        ranks = f" x {distributed.world_size} processes" if distributed is not None else ""
        runner.console.print(
            f"training {cfg.algo} on {env.num_envs} envs{ranks} ({device}), terrain {cfg.terrain}, "
            f"iterations {runner.iteration}..{cfg.runner.max_iterations}, logs in {log_dir}"
        )
    from slr_warp.signals import interrupt_on_stop_signals
    from slr_warp.runners.non_finite import NonFiniteTraining

    try:
        # SIGINT / SIGTERM: finish the iteration, checkpoint, exit; a second signal: exit at once
        with interrupt_on_stop_signals(defer=True) as stop:
            runner.learn(remaining, stop=stop)
    except NonFiniteTraining as exc:
        if distributed is not None:
            distributed.close(synchronize=False)
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except BaseException:
        if distributed is not None:
            distributed.close(synchronize=False)
        raise
    if distributed is not None:
        if runner.is_main:
            runner.writer.close()
        distributed.exit(stop.exit_code or 0)  # does not return
    return stop.exit_code or 0  # 130 / 143 after a stop signal, like the shell, once the checkpoint is written


if __name__ == "__main__":
    sys.exit(main())

"""``train_slr.py`` / ``slr-train``: train a Go2 locomotion policy (SLR by default)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from slr_warp.algorithms.config import ARCHITECTURES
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
    p.add_argument("--arch", default=None, choices=sorted(ARCHITECTURES),
                   help="network sizes: paper (table A3) or released (the released code's encoder [256, 128, 64] "
                   "and transition model [32]); default: the method's own (slr: paper, slr-released: released)")
    p.add_argument("--kp", type=float, default=None, help="joint PD stiffness in N m/rad (overrides --control)")
    p.add_argument("--kd", type=float, default=None, help="joint PD damping in N m s/rad (overrides --control)")
    p.add_argument("--non-colliding", nargs="+", default=[], metavar="GEOM",
                   help="leg geoms that collide with nothing (hips, thighs, calves or geom names of "
                   "assets/go2/go2.xml); default: every geom collides, as in the paper")
    p.add_argument("--set", dest="overrides", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                   help="change config fields by their config.json keys, after the presets above, e.g. "
                   "--set env.randomization.restitution=false env.randomization.friction_range=0.2,1.25")
    p.add_argument("--log-dir", default=None, help="run directory (default: runs/<algo>_<time>)")
    p.add_argument("--resume", default=None, help="checkpoint (model_N.pt) to continue from, or an imported policy "
                   "(slr-eval import) to start a new run from")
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
                        spawn=args.spawn, arch=args.arch, kp=args.kp, kd=args.kd, non_colliding=args.non_colliding,
                        overrides=args.overrides, max_iterations=args.max_iterations,
                        save_interval=args.save_interval, capture_policy=args.capture_policy,
                        capture_update=args.capture_update)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from slr_warp.signals import run_command

    return run_command(lambda stop: _train(args, stop), "train_slr.py")


def _error(text: str, code: int = 2) -> int:
    print(f"error: {text}", file=sys.stderr)
    return code


def _train(args: argparse.Namespace, stop) -> int:
    """The command after parsing: every check first (config, device, memory, checkpoint, folder),
    then the run. ``stop``: the command's :class:`~slr_warp.signals.StopSignal`."""
    try:
        cfg = config_from_args(args)
    except ConfigError as exc:
        return _error(str(exc))
    from slr_warp.envs.device import start_device

    device, problem = start_device(args.device, args.verbose)
    if problem:
        return _error(problem)
    from slr_warp.runners.memory import memory_problem

    problem = memory_problem(cfg, device)  # before anything is allocated
    if problem:
        return _error(problem)
    from slr_warp.runners import checkpoint as ckpt

    resumed = None
    if args.resume:  # a missing, damaged, non-finite, foreign or mismatched checkpoint: refused before anything
        try:
            resumed = ckpt.read(Path(args.resume))
            ckpt.check_compatible(resumed, cfg)
            int(resumed["iteration"])
        except ckpt.CheckpointError as exc:
            return _error(str(exc))
        except (KeyError, TypeError, ValueError):
            return _error(f"'{args.resume}' stores no iteration: it was not written by slr-warp's trainer; resume "
                          "from a model_N.pt of a run folder, or import a policy with slr-eval import")
    from_weights = resumed is not None and ckpt.starts_from_weights(resumed)
    told = {item.split("=", 1)[0].strip() for text in args.overrides for item in text.split()}
    if from_weights:  # an imported policy: a new run that starts from its weights
        cfg.runner.init_weights = str(Path(args.resume).resolve())
        if "runner.critic_warmup_iterations" not in told:
            from slr_warp.runners.config import WEIGHTS_START_WARMUP

            cfg.runner.critic_warmup_iterations = WEIGHTS_START_WARMUP
            print(f"starting from the weights of {args.resume}: the fresh critic trains alone for the first "
                  f"{WEIGHTS_START_WARMUP} iterations (--set runner.critic_warmup_iterations=0 trains all at once)")
    elif resumed is not None:  # a resumed run keeps the record of where it started, and its warm-up
        import json

        saved_runner = json.loads(resumed["config"]).get("runner", {})
        cfg.runner.init_weights = saved_runner.get("init_weights") or None
        if "runner.critic_warmup_iterations" not in told:
            cfg.runner.critic_warmup_iterations = int(saved_runner.get("critic_warmup_iterations", 0))
    if resumed is not None and not from_weights:
        log_dir = Path(args.log_dir) if args.log_dir else Path(args.resume).resolve().parent
    else:
        log_dir = Path(args.log_dir or f"runs/{args.algo}_{time.strftime('%Y%m%d_%H%M%S')}")
    problem = unwritable(log_dir, keep=False)  # the lock makes the folder once everything else is known good
    if problem:
        return _error(f"cannot write the run to '{log_dir}': {problem}")
    from slr_warp.runners import distributed as dist_mod

    distributed, device = dist_mod.from_environment(device)
    from slr_warp.outputs import empty_folders_removed

    lock = None
    with empty_folders_removed(log_dir):  # refused or stopped before anything was written: no folder is left
        try:
            problem = None
            if distributed is None or distributed.is_main:  # rank 0 writes the folder
                lock, problem = _claim(log_dir, args, None if from_weights else resumed, cfg)
            if distributed is not None:
                problem = distributed.from_main(problem)
            if problem:
                return _error(problem)
            return _run(args, cfg, device, log_dir, resumed, distributed, stop)
        finally:
            if lock is not None:
                lock.release()


def _claim(log_dir: Path, args, resumed, cfg):
    """(the lock of ``log_dir``, or None; why the run may not write there, or None)."""
    from slr_warp.runners.run_folder import FolderInUse, RunLock, new_run_problem, resume_problem

    lock = RunLock(log_dir, f"--log-dir {log_dir}")
    try:
        lock.acquire()
    except FolderInUse as exc:
        return None, str(exc)
    if resumed is None:
        return lock, new_run_problem(log_dir)
    return lock, resume_problem(Path(args.resume), int(resumed["iteration"]), resumed["config"], log_dir, cfg)


def _run(args, cfg, device: str, log_dir: Path, resumed, distributed, stop) -> int:
    """Build the env and the runner, resume, train; the folder is this process's."""
    from slr_warp.envs.factory import TerrainSpecError, make_env
    from slr_warp.runners import checkpoint as ckpt
    from slr_warp.runners.on_policy_runner import OnPolicyRunner

    rank = distributed.rank if distributed is not None else 0
    import torch

    torch.manual_seed(cfg.seed + rank)  # parameters come from rank 0; actions differ per rank
    from slr_warp.envs.device import compile_notice

    try:
        with compile_notice():
            env = make_env(cfg, device, seed_offset=rank)
    except TerrainSpecError as exc:
        return _error(str(exc))
    runner = OnPolicyRunner(env, cfg, log_dir, distributed=distributed)
    if args.resume:
        try:
            runner.load(args.resume, resumed)
        except ckpt.CheckpointError as exc:
            return _error(str(exc))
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
    from slr_warp.runners.non_finite import NonFiniteTraining

    try:
        # SIGINT / SIGTERM: finish the iteration, checkpoint, exit; a second signal: exit at once
        with stop.deferred():
            runner.learn(remaining, stop=stop)
    except (NonFiniteTraining, OSError) as exc:  # non-finite learning; a full disk, a folder gone
        if distributed is not None:
            distributed.close(synchronize=False)
        return _error(str(exc), 1)
    except BaseException:
        if distributed is not None:
            distributed.close(synchronize=False)
        raise
    if stop.exit_code is not None and runner.is_main:
        print(f"train_slr.py: stopped at iteration {runner.iteration}", file=sys.stderr)
    if distributed is not None:
        if runner.is_main:
            runner.writer.close()
        distributed.exit(stop.exit_code or 0)  # does not return
    return stop.exit_code or 0  # 130 / 143 after a stop signal, like the shell, once the checkpoint is written


if __name__ == "__main__":
    sys.exit(main())

"""Compile the Warp kernels of a training run for a CUDA GPU ahead of time, on any machine.

``python -m slr_warp.tools.precompile --arch 90`` builds a small environment and a trainer on the CPU,
runs a few steps and one training iteration so that every Warp module they use (this project's
kernels, Newton's and MuJoCo-Warp's, including the kernels MuJoCo-Warp generates for the Go2
model) is loaded, then compiles each of them for the GPU architecture ``--arch`` (90: H100/H200,
80: A100, 89: L40/RTX 4090, 86: RTX 30xx) with Warp's NVRTC, which needs no GPU or driver.

The compiled files go into Warp's kernel cache (``~/.cache/warp/<warp version>``, or
``$WARP_CACHE_PATH/<warp version>``: Warp adds its version to the folder that variable names),
where a GPU run with the same Warp version finds them instead of compiling for a minute or two at
its first step. ``--cache-dir`` writes them elsewhere, to copy into that versioned folder on the
GPU machine. Both of Warp's CUDA formats are written by default: Warp
loads PTX when the driver is at least as new as its CUDA toolkit and CUBIN otherwise.

Kernels whose code depends on the device (a few tiled MuJoCo-Warp kernels are launched with a
CUDA-only block size) are not covered and still compile on the GPU at first use.
The files are named and laid out as Warp names its own cache entries (the module's content hash
and the block size it is launched with on CUDA), so that Warp's loader takes them as its own.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import warp as wp

from slr_warp.checks import number_problems, output_problems
from slr_warp.envs.terrain import TerrainSpecError, terrain_from_spec
from slr_warp.runners.config import ALGORITHMS

FORMATS = {"cubin": (False,), "ptx": (True,), "both": (False, True)}


def _warp_context():
    """Warp's internal ``context`` module (its module registry and NVRTC runtime)."""
    try:
        from warp._src import context
    except ImportError as exc:  # internal to Warp
        raise RuntimeError(f"this Warp version ({wp.__version__}) has no warp._src.context; "
                           "precompiling needs warp-lang 1.19 or 1.20") from exc
    return context


def _module_registry() -> dict:
    registry = getattr(_warp_context(), "user_modules", None)
    if registry is None:
        raise RuntimeError(f"this Warp version ({wp.__version__}) does not expose its module registry; "
                           "precompiling needs warp-lang 1.19 or 1.20")
    return registry


def loaded_modules(prefixes: list[str] | None = None) -> list[wp.Module]:
    """Warp modules with kernels that were loaded on some device in this process, optionally only
    those whose name starts with one of ``prefixes``."""
    mods = [m for m in _module_registry().values() if m.kernels and getattr(m, "execs", None)]
    if prefixes:
        mods = [m for m in mods if any(m.name.startswith(p) for p in prefixes)]
    return sorted(mods, key=lambda m: m.name)


def supported_archs() -> list[int]:
    """GPU architectures this Warp build's NVRTC compiles for (empty without NVRTC)."""
    wp.init()
    runtime = getattr(_warp_context(), "runtime", None)
    return sorted(getattr(runtime, "nvrtc_supported_archs", None) or [])


def warm_up(terrains: list[str], num_envs: int, algo: str, steps: int = 4) -> None:
    """Load every module a training run uses: build the env and trainer on the CPU, step the env
    (as ``env.step`` does in training), and run one collection and one update per terrain; on a
    heightfield also step an env with the surface foot contact (``env.solver.foot_contact``)."""
    import tempfile

    import torch

    from slr_warp.envs.factory import make_env
    from slr_warp.runners.config import train_config
    from slr_warp.runners.on_policy_runner import OnPolicyRunner

    for terrain in terrains:
        cfg = train_config(algo, num_envs=num_envs, terrain=terrain)
        env = make_env(cfg, "cpu")
        zeros = torch.zeros(num_envs, env.num_actions)
        for _ in range(steps):
            env.step(zeros)
        with tempfile.TemporaryDirectory() as log_dir:
            runner = OnPolicyRunner(env, cfg, log_dir=log_dir)
            runner.collect()
            runner.alg.update(runner.storage)
        if env.terrain is not None:
            cfg.env.solver.foot_contact = "surface"
            surface = make_env(cfg, "cpu")
            for _ in range(steps):
                surface.step(zeros)


def precompile(arch: int, prefixes: list[str] | None = None, formats: str = "both",
               cache_dir: str | Path | None = None) -> list[Path]:
    """Compile the loaded modules (see ``loaded_modules``) for ``arch``; returns the files written
    or found. ``cache_dir`` defaults to Warp's kernel cache folder."""
    if formats not in FORMATS:
        raise ValueError(f"formats={formats!r}: use one of {', '.join(FORMATS)}")
    mods = loaded_modules(prefixes)
    if not mods:
        raise RuntimeError("no loaded Warp module matches " + (", ".join(prefixes) if prefixes else "(any)")
                           + ": launch the kernels first (warm_up) or widen --only")
    paths = []
    for m in mods:
        module_dir = None
        if cache_dir is not None:
            module_dir = Path(cache_dir) / m.get_module_identifier(block_dim=m.options["block_dim"])
        for use_ptx in FORMATS[formats]:
            paths += wp.compile_aot_module(m, arch=arch, module_dir=module_dir, use_ptx=use_ptx)
    return paths


def main(argv: list[str] | None = None) -> int:
    from slr_warp.signals import run_command

    return run_command(lambda stop: _main(argv), "slr-precompile")


def _main(argv: list[str] | None) -> int:
    p = argparse.ArgumentParser(prog="slr-precompile", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    p.add_argument("--arch", type=int, required=True, help="CUDA compute capability x10: 90 for H100/H200, 80 for A100")
    p.add_argument("--terrain", nargs="+", default=["rough", "plane"], help="terrains whose runs to cover")
    p.add_argument("--algo", default="slr", choices=sorted(ALGORITHMS))
    p.add_argument("--num-envs", type=int, default=8, help="worlds of the CPU warm-up (any small number)")
    p.add_argument("--format", choices=sorted(FORMATS), default="both", dest="formats")
    p.add_argument("--cache-dir", default=None, help="write here instead of Warp's kernel cache folder")
    p.add_argument("--only", nargs="+", default=None, metavar="PREFIX",
                   help="compile only the modules whose name starts with one of these (e.g. slr_warp.kernels)")
    args = p.parse_args(argv)
    archs = supported_archs()
    if not archs:
        p.error("this Warp build has no NVRTC, so it cannot compile CUDA kernels without a GPU")
    if args.arch not in archs:
        p.error(f"--arch {args.arch}: this Warp build compiles for {', '.join(map(str, archs))} "
                "(compute capability x10, e.g. 90 for H100/H200)")
    problems = number_problems({"--num-envs": (args.num_envs, ">=1")})
    for prefix in args.only or ():
        if importlib.util.find_spec(prefix.split(".")[0]) is None:
            problems.append(f"--only {prefix}: no package {prefix.split('.')[0]!r} is installed, so no Warp module "
                            "name starts with it (prefixes such as slr_warp.kernels, mujoco_warp, newton)")
    problems += output_problems({"--cache-dir": args.cache_dir})
    if problems:
        p.error("; ".join(problems))
    try:
        for terrain in args.terrain:
            terrain_from_spec(terrain)
    except TerrainSpecError as exc:
        p.error(str(exc))
    from slr_warp.runners.config import train_config
    from slr_warp.runners.memory import memory_problem

    if problem := memory_problem(train_config(args.algo, num_envs=args.num_envs), "cpu"):  # the warm-up runs on the CPU
        p.error(problem)
    t0 = time.perf_counter()
    warm_up(args.terrain, args.num_envs, args.algo)
    t1 = time.perf_counter()
    try:
        paths = precompile(args.arch, args.only, args.formats, args.cache_dir)
    except RuntimeError as exc:
        raise SystemExit(f"error: {exc}") from None
    where = args.cache_dir or wp.config.kernel_cache_dir
    print(f"precompiled {len(loaded_modules(args.only))} Warp modules for sm_{args.arch} ({args.formats}, "
          f"{len(paths)} files) into {where} with warp-lang {wp.__version__}: warm-up {t1 - t0:.0f} s, "
          f"compilation {time.perf_counter() - t1:.0f} s. A GPU run with the same Warp version finds them in "
          f"its kernel cache folder (~/.cache/warp/{wp.__version__}, or $WARP_CACHE_PATH/{wp.__version__}).")
    return 0


if __name__ == "__main__":
    sys.exit(main())

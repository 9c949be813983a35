"""What the benchmark command measures, one (terrain, env count) at a time.

For each size, in env-steps/s (one env step = ``decimation`` physics steps of every world):
physics only (the solver substeps, graph-captured), the full env step eagerly and replayed as a
graph, a rollout with policy inference, and whole training iterations (collection + learning);
on CUDA also peak memory, the graph-captured policy and update, and a per-kernel profile. The
command line and the table are :mod:`slr_warp.tools.bench`.
"""

from __future__ import annotations

import contextlib
import platform
import sys
import time
from dataclasses import dataclass

import torch
import warp as wp

from slr_warp.algorithms.captured_update import CapturedUpdate
from slr_warp.envs.config import EnvConfig, SolverConfig
from slr_warp.envs.factory import make_env
from slr_warp.runners.captured_act import CapturedAct
from slr_warp.runners.config import train_config
from slr_warp.runners.on_policy_runner import OnPolicyRunner

GRAPHS = ("policy", "update")
"""The CUDA graphs a benchmark can time: the captured policy step and the captured minibatch update."""


def _sync(device: str) -> None:
    wp.synchronize_device(device)
    if device.startswith("cuda"):
        torch.cuda.synchronize(device)


def _rate(fn, steps: int, num_envs: int, device: str) -> float:
    fn()  # warm-up
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        fn()
    _sync(device)
    return steps * num_envs / (time.perf_counter() - t0)


@dataclass(frozen=True)
class EnvVariant:
    """The env options a benchmark command changes from the training defaults, for every figure
    it takes: ``non_colliding`` leg geoms taken out of collision (``EnvConfig.non_colliding_geoms``),
    ``foot_contact`` (``SolverConfig.foot_contact``), ``cuda_stream`` (``EnvConfig.cuda_stream``)."""

    non_colliding: tuple[str, ...] = ()
    foot_contact: str = SolverConfig.foot_contact
    cuda_stream: str = EnvConfig.cuda_stream

    def apply(self, env_cfg) -> None:
        """Set the options on ``env_cfg`` (an :class:`EnvConfig`), in place."""
        env_cfg.non_colliding_geoms = tuple(self.non_colliding)
        env_cfg.solver.foot_contact = self.foot_contact
        env_cfg.cuda_stream = self.cuda_stream

    def row(self) -> dict:
        """The options as the fields of a JSON row."""
        return {"non_colliding": list(self.non_colliding), "foot_contact": self.foot_contact,
                "cuda_stream": self.cuda_stream}


def _landed_env(num_envs: int, device: str, terrain: str, algo: str, variant: EnvVariant = EnvVariant()):
    """(cfg, env, zero actions) after 50 zero-action steps, so that every timing sees robots
    standing on the ground with the same contact load; ``variant``'s options are applied."""
    cfg = train_config(algo, num_envs=num_envs, terrain=terrain)
    variant.apply(cfg.env)
    env = make_env(cfg, device)
    zeros = torch.zeros(num_envs, env.num_actions, device=env.obs_t.device)
    for _ in range(50):
        env.step(zeros)
    return cfg, env, zeros


def _physics_rate(env, steps: int) -> float:
    """Env-steps/s of the solver substeps alone (``decimation`` per env step), captured as a graph
    with the solver's current options."""
    with wp.ScopedDevice(env.device):
        def physics():
            for _ in range(env.cfg.decimation):
                env.solver.step(env.state_0, env.state_1, env.control, None, env.cfg.sim_dt)
                env.state_0, env.state_1 = env.state_1, env.state_0

        physics()
        with wp.ScopedCapture(device=env.device) as cap:
            physics()
        return _rate(lambda: wp.capture_launch(cap.graph), steps, env.num_envs, env.device)


def _record(out: dict, key: str, value) -> None:
    """Store one figure and print it at once (stderr), so that a run cut short still shows it."""
    out[key] = value
    _show(out, key, value)


def _show(out: dict, key: str, value) -> None:
    shown = f"{value:,.4g}" if isinstance(value, float) else value
    print(f"  [{out['terrain']} {out['num_envs']}] {key}: {shown}", file=sys.stderr, flush=True)


def bench_one(num_envs: int, device: str, steps: int, iterations: int, terrain: str, algo: str,
              profile: bool = False, graphs: tuple[str, ...] = GRAPHS, variant: EnvVariant = EnvVariant()) -> dict:
    """Every figure of one (terrain, env count); ``graphs`` names the CUDA-graph timings to add on
    CUDA, in that order (of :data:`GRAPHS`); ``variant``: the env options changed for every
    figure (:class:`EnvVariant`)."""
    unknown = [g for g in graphs if g not in GRAPHS]
    if unknown:
        raise ValueError(f"graphs {unknown}: use some of {', '.join(GRAPHS)}")
    t0 = time.perf_counter()
    cfg, env, zeros = _landed_env(num_envs, device, terrain, algo, variant)
    out = {"num_envs": num_envs, "terrain": terrain, "algo": algo, **variant.row()}
    _record(out, "setup_s", time.perf_counter() - t0)  # building, kernel compilation, landing
    _record(out, "physics_steps_per_s", _physics_rate(env, steps))
    _record(out, "env_steps_per_s_graph", _rate(lambda: env.step(zeros), steps, num_envs, device))
    with _eager(env):
        _record(out, "env_steps_per_s_eager", _rate(lambda: env.step(zeros), max(steps // 4, 2), num_envs, device))
    if profile:
        try:
            out["profile"] = profile_step(env, 10)
            if out["profile"]:
                _show(out, "profile ms per step", out["profile"]["ms_per_step"])
        except Exception as exc:  # keep the throughput figures if CUDA activity timing is unavailable
            out["profile_error"] = f"{type(exc).__name__}: {exc}"[:2000]
    out["env_overhead_vs_physics"] = out["physics_steps_per_s"] / out["env_steps_per_s_graph"] - 1.0

    runner = OnPolicyRunner(env, cfg, log_dir="/tmp/slr_bench")
    _record(out, "rollout_steps_per_s", _rate(_rollout(env, runner.policy_step), steps, num_envs, device))
    if device.startswith("cuda"):
        torch.cuda.reset_peak_memory_stats(device)
    collect, learn = 0.0, 0.0
    runner.collect()
    runner.alg.update(runner.storage)  # warm-up iteration
    for _ in range(iterations):
        _sync(device)
        t0 = time.perf_counter()
        runner.collect()
        _sync(device)
        t1 = time.perf_counter()
        runner.alg.update(runner.storage)
        _sync(device)
        collect += t1 - t0
        learn += time.perf_counter() - t1
    samples = iterations * runner.storage.num_steps * num_envs
    _record(out, "train_steps_per_s", samples / (collect + learn))
    _record(out, "collection_s_per_iteration", collect / iterations)
    _record(out, "learning_s_per_iteration", learn / iterations)
    if device.startswith("cuda"):
        out["peak_gpu_memory_gib"] = torch.cuda.max_memory_allocated(device) / 2**30
        out["warp_mempool_gib"] = wp.get_mempool_used_mem_current(device) / 2**30
        # last: a failed capture may leave torch's CUDA generator unusable, and then the other
        # capture fails for that reason alone; "policy" / "update" time one of them on its own
        timings = {"policy": lambda: _captured_rollout(runner, steps, num_envs, device),
                   "update": lambda: _captured_learning(runner, iterations, device)}
        for graph in graphs:
            out.update(timings[graph]())
    return out


@contextlib.contextmanager
def _eager(env):
    """Step ``env`` kernel by kernel inside the block instead of replaying its captured graph."""
    graph, env.graph = env.graph, None
    try:
        yield
    finally:
        env.graph = graph


def _rollout(env, act):
    """One rollout step: ``act()`` -> (PolicyStep, extras), then the env steps with its actions."""
    def step():
        with torch.inference_mode():
            env.step(act()[0].actions)
    return step


def _captured_rollout(runner, steps: int, num_envs: int, device: str) -> dict:
    """Rollout rate with the policy step replayed as a CUDA graph, and a check against eager inference."""
    try:
        with torch.inference_mode():
            captured = CapturedAct(runner.policy_step, runner.device)
            rate = _rate(_rollout(runner.env, captured), steps, num_envs, device)
            first = captured()[0].actions.clone()
            replay, eager = captured()[0], runner.policy_step()[0]
            matches = bool(
                torch.allclose(replay.mean, eager.mean, atol=1e-5) and torch.allclose(replay.value, eager.value, atol=1e-5)
                and not torch.equal(first, replay.actions)  # fresh noise every replay
            )
        return {"rollout_steps_per_s_captured_policy": rate, "captured_policy_matches_eager": matches}
    except Exception as exc:  # recorded, so that the size's other figures are still written
        return {"captured_policy_error": f"{type(exc).__name__}: {exc}"[:2000]}


def solver_sweep(num_envs: int, device: str, steps: int, terrain: str,
                 settings: list[tuple[int, int] | tuple[int, int, int]], algo: str = "slr",
                 variant: EnvVariant = EnvVariant()) -> list[dict]:
    """Physics-only rate for each (iterations, ls_iterations[, ccd_iterations]) cap of MuJoCo-Warp.

    One env is built; for every setting the solver's options are changed in place and the
    ``decimation`` substeps are captured again. Alongside the rate it reports how many solver
    iterations the worlds took on the last substep (mean and max over worlds), the share of
    worlds that stopped at the cap (whether a lower cap leaves the solution unconverged) and the
    contacts of the last substep. The third value caps the narrowphase's GJK / EPA iterations
    (MuJoCo's ``ccd_iterations``, 35 by default), which the heightfield pairs run per prism.
    ``variant``: the env options changed (:class:`EnvVariant`).
    """
    _, env, _ = _landed_env(num_envs, device, terrain, algo, variant)
    opt = env.solver.mjw_model.opt
    default = (opt.iterations, opt.ls_iterations, opt.ccd_iterations)
    out = []
    try:
        for setting in settings:
            iterations, ls_iterations = int(setting[0]), int(setting[1])
            ccd = int(setting[2]) if len(setting) > 2 else default[2]
            opt.iterations, opt.ls_iterations, opt.ccd_iterations = iterations, ls_iterations, ccd
            rate = _physics_rate(env, steps)
            niter = env.solver.mjw_data.solver_niter.numpy()
            out.append({
                "num_envs": num_envs, "terrain": terrain, **variant.row(), "iterations": iterations,
                "ls_iterations": ls_iterations, "ccd_iterations": ccd, "physics_steps_per_s": rate,
                "solver_niter_mean": float(niter.mean()), "solver_niter_max": int(niter.max()),
                "share_at_cap": float((niter >= iterations).mean()),
                "contacts_per_world": float(env.solver.mjw_data.nacon.numpy()[0]) / num_envs,
            })
    finally:
        opt.iterations, opt.ls_iterations, opt.ccd_iterations = default
    return out


def _captured_learning(runner, iterations: int, device: str) -> dict:
    """Learning time per iteration with each minibatch step replayed as a CUDA graph."""
    try:
        updater = CapturedUpdate(runner.alg, runner.storage)
        runner.collect()
        updater.update()  # warm-up steps and the capture
        learn = 0.0
        for _ in range(iterations):
            runner.collect()
            _sync(device)
            t0 = time.perf_counter()
            updater.update()
            _sync(device)
            learn += time.perf_counter() - t0
        return {"learning_s_per_iteration_captured": learn / iterations, "update_captured": updater.captured}
    except Exception as exc:
        return {"captured_update_error": f"{type(exc).__name__}: {exc}"[:2000]}


IN_SOLVER_STEP = ("contact_depth", "foot_contact")
"""Kernel modules of this project that run inside MuJoCo-Warp's step (collision hooks): physics."""


def project_kernel_names() -> set[str]:
    """Names of the Warp kernels this project defines around the physics (the env layer); the
    collision hooks' kernels (``IN_SOLVER_STEP``) run inside the solver step and count as physics."""
    import importlib
    import pkgutil

    import slr_warp.kernels as pkg

    names = set()
    for info in pkgutil.iter_modules(pkg.__path__):
        if info.name in IN_SOLVER_STEP:
            continue
        module = importlib.import_module(f"{pkg.__name__}.{info.name}")
        names.update(v.key for v in vars(module).values() if isinstance(v, wp.Kernel))
    return names


def profile_step(env, steps: int) -> dict:
    """Per-kernel GPU time of ``steps`` eager env steps (CUDA only), split into physics and env layer.

    Returns {"ms_per_step": {"physics": .., "env_layer": .., "other": ..}, "top": [(name, ms/step), ...]}.
    """
    if not env.device.startswith("cuda"):
        return {}
    zeros = torch.zeros(env.num_envs, env.num_actions, device=env.obs_t.device)
    with _eager(env):
        env.step(zeros)
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL | wp.TIMING_KERNEL_BUILTIN | wp.TIMING_MEMCPY | wp.TIMING_MEMSET)
        for _ in range(steps):
            env.step(zeros)
        results = wp.timing_end()
    ours = project_kernel_names()
    totals: dict[str, float] = {}
    for r in results:
        totals[r.name] = totals.get(r.name, 0.0) + r.elapsed / steps
    split = {"physics": 0.0, "env_layer": 0.0, "other": 0.0}
    for name, ms in totals.items():
        base = name.removeprefix("forward kernel ").removeprefix("backward kernel ")
        if any(base == k or base.startswith(k + "_") for k in ours):
            split["env_layer"] += ms
        elif name.startswith("forward kernel"):
            split["physics"] += ms
        else:
            split["other"] += ms  # Warp's built-in copies and fills, memsets
    top = sorted(totals.items(), key=lambda kv: -kv[1])[:25]
    return {"ms_per_step": split, "top": top}


def device_name(device: str) -> str:
    if device.startswith("cuda"):
        return torch.cuda.get_device_name(device)
    return f"CPU ({platform.processor() or platform.machine()})"

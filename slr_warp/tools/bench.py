"""Throughput benchmark: ``python -m slr_warp.tools.bench --device cuda --num-envs 1024 4096``.

For each env count it measures, in env-steps/s (one env step = ``decimation`` physics steps of
every world): physics only (the solver substeps, graph-captured), the full env step eagerly and
replayed as a graph, a rollout with policy inference, and whole training iterations (collection +
learning). It prints a table with the device name and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from slr_warp.checks import number_problems, output_file_problems
from slr_warp.envs.config import CUDA_STREAMS, FOOT_CONTACTS, EnvConfig, SolverConfig
from slr_warp.robots import go2
from slr_warp.runners.config import ALGORITHMS

CAPTURED = {"both": ("policy", "update"), "policy": ("policy",), "update": ("update",), "none": ()}
"""``--captured``: the CUDA graphs timed on the last size (both: the policy first)."""


def main(argv: list[str] | None = None) -> int:
    from slr_warp.signals import run_command

    return run_command(lambda stop: _main(argv), "bench")


WRITER = "python -m slr_warp.tools.bench"
"""The name the benchmark's JSON is recorded under (it replaces only a JSON it wrote)."""


def _main(argv: list[str] | None) -> int:
    p = argparse.ArgumentParser(prog="python -m slr_warp.tools.bench", description=__doc__, allow_abbrev=False)
    p.add_argument("--device", default="cuda")
    p.add_argument("--num-envs", type=int, nargs="+", default=[1024, 4096, 8192, 16384])
    p.add_argument("--terrain", nargs="+", default=["plane"])
    p.add_argument("--algo", default="slr", choices=sorted(ALGORITHMS))
    p.add_argument("--steps", type=int, default=200, help="env steps per timing")
    p.add_argument("--iterations", type=int, default=3, help="training iterations timed")
    p.add_argument("--json", default=None, help="write the results here")
    p.add_argument("--profile", action="store_true", help="also time every GPU kernel of an eager env step")
    p.add_argument("--captured", choices=tuple(CAPTURED), default="both",
                   help="CUDA graph timings on the last size: policy step, minibatch update, both or none")
    p.add_argument("--solver-sweep", nargs="+", default=None, metavar="IT,LS[,CCD]",
                   help="only time the physics for these solver caps, e.g. 10,20 4,10 10,20,8 (CCD: the "
                   "narrowphase's GJK/EPA iterations, MuJoCo's 35 by default)")
    p.add_argument("--non-colliding", nargs="+", default=[], metavar="GEOM",
                   help="leg geoms that collide with nothing in every timing: hips, thighs, calves or geom "
                   "names of assets/go2/go2.xml (default: every geom collides)")
    p.add_argument("--foot-contact", choices=FOOT_CONTACTS, default=SolverConfig.foot_contact,
                   help="how the feet collide with a heightfield (env.solver.foot_contact): MuJoCo-Warp's prisms "
                   "or one surface contact per foot (two in a concave crease)")
    p.add_argument("--cuda-stream", choices=CUDA_STREAMS, default=EnvConfig.cuda_stream,
                   help="the CUDA stream Warp and torch share (env.cuda_stream): Warp's own, blocking stream or a "
                   "non-blocking stream made by torch")
    args = p.parse_args(argv)
    problems = number_problems({"--num-envs": (args.num_envs, ">=1"), "--steps": (args.steps, ">=1"),
                                "--iterations": (args.iterations, ">=1")})
    problems += output_file_problems({"--json": args.json})
    if args.json and not problems:
        from slr_warp.outputs import overwrite_problems

        problems += overwrite_problems({args.json: WRITER})
    try:
        args.non_colliding = list(go2.leg_geoms(args.non_colliding))  # groups as geom names
    except ValueError as exc:
        problems.append(f"--non-colliding: {exc}")
    if problems:
        p.error("; ".join(problems))
    try:
        caps = _parse_caps(args.solver_sweep) if args.solver_sweep else None
    except ValueError as exc:
        p.error(str(exc))
    # torch, Warp and the simulator load only once the command line is known to be good
    from slr_warp.envs.device import DeviceError, resolve_device
    from slr_warp.envs.terrain import TerrainSpecError, terrain_from_spec
    from slr_warp.runners.config import train_config
    from slr_warp.runners.memory import memory_problem

    try:
        device = resolve_device(args.device)
        if problem := memory_problem(train_config(args.algo, num_envs=max(args.num_envs)), device):
            p.error(problem)
        for terrain in args.terrain:
            terrain_from_spec(terrain)  # an unknown name or unreadable scene fails here, not after a size
    except (DeviceError, TerrainSpecError) as exc:
        p.error(str(exc))
    from slr_warp.tools.throughput import EnvVariant, bench_one, device_name
    args.variant = EnvVariant(tuple(args.non_colliding), args.foot_contact, args.cuda_stream)
    results = {"device": device_name(device), "date": time.strftime("%Y-%m-%d"), "command": " ".join(sys.argv), "runs": []}
    if caps:
        return _main_sweep(args, caps, device, results)
    sizes = [(terrain, n) for terrain in args.terrain for n in args.num_envs]
    for terrain, n in sizes:
        # the graph-captured policy and update are timed once, on the last size: if a capture
        # fails, torch's CUDA generator can stay unusable for the rest of the process
        last = (terrain, n) == sizes[-1]
        r = bench_one(n, device, args.steps, args.iterations, terrain, args.algo, args.profile,
                      graphs=CAPTURED[args.captured] if last else (), variant=args.variant)
        results["runs"].append(r)
        print(json.dumps(r), flush=True)
        _write_json(args.json, results)  # after every size, so that a run cut short keeps what it measured
    print(format_table(results))
    return 0


def _write_json(path: str | None, results: dict) -> None:
    """The results so far, written whole (a stop leaves the last whole file)."""
    if path:
        from slr_warp.outputs import write_text_atomic

        write_text_atomic(path, json.dumps(results, indent=2), WRITER)


def _parse_caps(items: list[str]) -> list[tuple[int, ...]]:
    caps = []
    for item in items:
        try:
            values = tuple(int(v) for v in item.split(","))
        except ValueError:
            values = ()
        if len(values) not in (2, 3):
            raise ValueError(f"--solver-sweep takes ITERATIONS,LS_ITERATIONS[,CCD_ITERATIONS] such as 10,20 or "
                             f"10,20,8; got {item!r}")
        if min(values) < 1:
            raise ValueError(f"--solver-sweep caps must be >= 1, got {item!r}")
        caps.append(values)
    return caps


def _main_sweep(args, caps: list[tuple[int, ...]], device: str, results: dict) -> int:
    from slr_warp.tools.throughput import solver_sweep

    results["solver_sweep"] = []
    for terrain in args.terrain:
        for n in args.num_envs:
            results["solver_sweep"] += solver_sweep(n, device, args.steps, terrain, caps, args.algo, args.variant)
            _write_json(args.json, results)
    print("\n".join([f"Device: {results['device']} ({results['date']})", "", *_variant_lines(results["solver_sweep"])]))
    print("| terrain | envs | iterations | ls_iterations | ccd_iterations | physics env-steps/s "
          "| solver iterations mean / max | worlds at cap | contacts per world |")
    print("|" + "---|" * 9)
    for r in results["solver_sweep"]:
        print(f"| {r['terrain']} | {r['num_envs']} | {r['iterations']} | {r['ls_iterations']} | {r['ccd_iterations']} | "
              f"{r['physics_steps_per_s']:,.0f} | {r['solver_niter_mean']:.2f} / {r['solver_niter_max']} | "
              f"{100 * r['share_at_cap']:.1f}% | {r['contacts_per_world']:.2f} |")
    return 0


def _variant_lines(rows: list[dict]) -> list[str]:
    """One line (and a blank) per env option the rows changed from the training default."""
    lines = []
    excluded = sorted({g for r in rows for g in r.get("non_colliding", [])})
    if excluded:
        lines += [f"Not colliding: {', '.join(excluded)}", ""]
    default_feet, default_stream = SolverConfig.foot_contact, EnvConfig.cuda_stream
    feet = sorted({r.get("foot_contact", default_feet) for r in rows} - {default_feet})
    if feet:
        lines += [f"Foot contact: {', '.join(feet)}", ""]
    streams = sorted({r.get("cuda_stream", default_stream) for r in rows} - {default_stream})
    if streams:
        lines += [f"CUDA stream: {', '.join(streams)}", ""]
    return lines


def format_table(results: dict) -> str:
    head = ("| terrain | envs | physics | env (graph) | env (eager) | env overhead | rollout | rollout (graph policy) | "
            "train | collect s/it | learn s/it | learn s/it (graph) | peak GPU GiB |")
    lines = [f"Device: {results['device']} ({results['date']})", "", *_variant_lines(results["runs"])]
    lines += [head, "|" + "---|" * 13]
    for r in results["runs"]:
        captured = r.get("rollout_steps_per_s_captured_policy")
        memory = r.get("peak_gpu_memory_gib")
        learn_graph = r.get("learning_s_per_iteration_captured")
        lines.append(
            f"| {r['terrain']} | {r['num_envs']} | {r['physics_steps_per_s']:,.0f} | {r['env_steps_per_s_graph']:,.0f} | "
            f"{r['env_steps_per_s_eager']:,.0f} | {100 * r['env_overhead_vs_physics']:.1f}% | "
            f"{r['rollout_steps_per_s']:,.0f} | {f'{captured:,.0f}' if captured else '-'} | {r['train_steps_per_s']:,.0f} | "
            f"{r['collection_s_per_iteration']:.3f} | {r['learning_s_per_iteration']:.3f} | "
            f"{f'{learn_graph:.3f}' if learn_graph else '-'} | {f'{memory:.1f}' if memory is not None else '-'} |"
        )
    for r in results["runs"]:
        prof = r.get("profile")
        if prof:
            ms = prof["ms_per_step"]
            lines.append(
                f"\nprofile, {r['terrain']} {r['num_envs']} envs (eager step, ms per env step): physics {ms['physics']:.3f}, "
                f"env layer {ms['env_layer']:.3f}, copies/fills {ms['other']:.3f}; top kernels:"
            )
            lines += [f"  {ms_k:8.3f}  {name}" for name, ms_k in prof["top"][:12]]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())

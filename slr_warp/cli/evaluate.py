"""``python -m slr_warp.cli.evaluate`` / ``slr-eval``: evaluate, plot, export and play trained policies.

Subcommands: ``velocity`` (LVTE/AVTE, paper Table 1), ``terrain`` (stairs, steps, slopes, curb,
rough ground), ``latent`` (t-SNE of z on the analysis course), ``curves`` (training curves from
TensorBoard logs), ``export`` (TorchScript + ONNX + JSON), ``play`` (USD recording) and
``sim2sim`` (the ONNX policy in plain MuJoCo). Bad input exits with status 2 and a message.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path


def _common(p: argparse.ArgumentParser, *, checkpoint: bool = True, out_dir: bool = True) -> None:
    if checkpoint:
        p.add_argument("checkpoint", help="training checkpoint (model_N.pt)")
    p.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N (default: cpu)")
    if out_dir:
        p.add_argument("--out-dir", default=None, help="output folder (default: <checkpoint folder>/eval)")
    p.add_argument("--label", default=None, help="method label in tables and plots (default: the method)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="slr-eval", description="Evaluate trained Go2 policies (slr-warp).",
                                allow_abbrev=False)
    p.add_argument("--verbose", action="store_true", help="keep Warp's start-up and kernel-loading messages")
    sub = p.add_subparsers(dest="subcommand", required=True, metavar="COMMAND")

    v = sub.add_parser("velocity", help="velocity tracking on flat ground: LVTE and AVTE", allow_abbrev=False)
    v.add_argument("checkpoint", nargs="+", help="one or more checkpoints (e.g. training seeds of one method)")
    _common(v, checkpoint=False)
    v.add_argument("--num-envs", type=int, default=256)
    v.add_argument("--ranges", type=float, nargs="+", default=[1.0, 2.0], help="command half-widths r: [-r, r]")
    v.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="evaluation seeds (command draws)")
    v.add_argument("--commands-per-env", type=int, default=4)
    v.add_argument("--hold", type=float, default=5.0, help="seconds each command is held")
    v.add_argument("--settle", type=float, default=2.0, help="seconds not measured after each command change")
    v.add_argument("--name", default="velocity", help="output file stem")

    t = sub.add_parser("terrain", help="terrain tests: stairs, steps, slopes, curb, rough ground", allow_abbrev=False)
    _common(t)
    t.add_argument("--track", action="append", default=None, metavar="KIND[:KEY=VALUE,...]",
                   help="a test track (repeatable), e.g. stairs_up:height=0.16,tread=0.29 or step:height=0.2; "
                        "default: the full suite")
    t.add_argument("--trials", type=int, default=8, help="robots per track")
    t.add_argument("--speed", type=float, default=0.5, help="commanded forward speed [m/s]")
    t.add_argument("--time-limit", type=float, default=20.0, help="seconds per trial")
    t.add_argument("--spawn-offset", type=float, default=0.2, help="uniform spawn offset in x and y [m]")
    t.add_argument("--horizontal-scale", type=float, default=0.058, help="height-sample spacing [m]")
    t.add_argument("--seed", type=int, default=1)
    t.add_argument("--name", default="terrain")

    la = sub.add_parser("latent", help="t-SNE of the SLR latent on the analysis course", allow_abbrev=False)
    _common(la)
    la.add_argument("--num-envs", type=int, default=4)
    la.add_argument("--speed", type=float, default=0.5, help="commanded forward speed [m/s]")
    la.add_argument("--time-limit", type=float, default=None, help="seconds (default: course length / speed + 10)")
    la.add_argument("--max-points", type=int, default=5000)
    la.add_argument("--perplexity", type=float, default=30.0)
    la.add_argument("--seed", type=int, default=1)
    la.add_argument("--name", default="latent_tsne")

    c = sub.add_parser("curves", help="training curves (mean ± std over runs) from TensorBoard logs",
                       allow_abbrev=False)
    c.add_argument("runs", nargs="+", metavar="[LABEL=]RUN_DIR", help="run folders with event files")
    c.add_argument("--tags", nargs="+", default=None, help="scalars (default: episode/reward terrain/mean_level)")
    c.add_argument("--smooth", type=int, default=1, help="moving-average window in logged points")
    c.add_argument("--out", default="training_curves.png", help="PNG path (a .json summary goes beside it)")

    e = sub.add_parser("export", help="export TorchScript, ONNX and metadata JSON", allow_abbrev=False)
    e.add_argument("checkpoint")
    e.add_argument("--out-dir", default=None, help="default: <checkpoint folder>/exported")
    e.add_argument("--name", default="policy")
    e.add_argument("--raw-actions", action="store_true", help="output raw actions instead of joint targets")

    pl = sub.add_parser("play", help="roll out with scripted commands and record a USD file", allow_abbrev=False)
    pl.add_argument("policy", help="checkpoint or exported TorchScript policy (.pt)")
    pl.add_argument("--device", default="cpu")
    pl.add_argument("--out", default=None, help="USD file (default: <policy folder>/play.usda)")
    pl.add_argument("--num-envs", type=int, default=2)
    pl.add_argument("--terrain", default="plane", help="plane, a preset (flat, rough, all-types, analysis), "
                                                       "'tests' (the terrain-test tracks) or a .usda scene")
    pl.add_argument("--command", action="append", default=None, metavar="VX,VY,YAW:SECONDS",
                    help="command segment (repeatable), e.g. 0.5,0,0:4; default: walk, turn, side-step, stand")
    pl.add_argument("--seed", type=int, default=1)
    pl.add_argument("--spacing", type=float, default=2.0, help="distance between robots on a plane [m]")

    vi = sub.add_parser("video", help="render the policy walking to an MP4 or GIF (MuJoCo, headless)",
                        allow_abbrev=False)
    vi.add_argument("policy", help="checkpoint or exported TorchScript policy (.pt)")
    vi.add_argument("--device", default="cpu", help="where the policy and the env run (default: cpu)")
    vi.add_argument("--out", default=None, help=".mp4 or .gif (default: <policy folder>/walk.mp4)")
    vi.add_argument("--robots", type=int, default=None, help="robots drawn side by side (default: 1, or one per "
                                                             "--track)")
    vi.add_argument("--terrain", default=None, help="plane (the default), a preset (flat, rough, all-types, "
                                                    "analysis), 'tests' (the terrain-test tracks) or a .usda scene")
    vi.add_argument("--track", action="append", default=None, metavar="KIND[:KEY=VALUE,...]",
                    help="a terrain-test track (repeatable, as for 'terrain'; implies --terrain tests), e.g. "
                         "stairs_up or step:height=0.2")
    vi.add_argument("--command", action="append", default=None, metavar="VX,VY,YAW:SECONDS",
                    help="command segment (repeatable), e.g. 0.5,0,0:4; default: walk, turn, side-step, stand")
    vi.add_argument("--width", type=int, default=640, help="width of one robot's picture [px]")
    vi.add_argument("--height", type=int, default=480, help="height [px]")
    vi.add_argument("--fps", type=int, default=25)
    vi.add_argument("--seed", type=int, default=1)

    s = sub.add_parser("sim2sim", help="run the exported ONNX policy in plain MuJoCo", allow_abbrev=False)
    s.add_argument("policy", help="policy.onnx (with policy.json beside it) or a checkpoint to export first")
    s.add_argument("--metadata", default=None, help="metadata JSON (default: beside the .onnx)")
    s.add_argument("--command", default="0.5,0,0", metavar="VX,VY,YAW")
    s.add_argument("--duration", type=float, default=10.0, help="seconds")
    s.add_argument("--out-dir", default=None, help="default: the policy's folder")
    p.subcommands = sub.choices  # name -> parser, so that a subcommand's own usage goes with its errors
    return p


def _out_dir(args: argparse.Namespace, source: str, default: str = "eval") -> Path:
    return Path(args.out_dir) if args.out_dir else Path(source).resolve().parent / default


def _print_report(paths: dict[str, Path], table: str | None = None) -> None:
    if table:
        print(table)
    for kind, path in paths.items():
        print(f"{kind}: {path}")


def _velocity(args: argparse.Namespace) -> None:
    from slr_warp.evaluation.reporting import write_report
    from slr_warp.evaluation.velocity import TABLE_TITLE, VelocityProtocol, evaluate_velocity, velocity_table

    protocol = VelocityProtocol(num_envs=args.num_envs, ranges=tuple(args.ranges), seeds=tuple(args.seeds),
                                commands_per_env=args.commands_per_env, hold_s=args.hold, settle_s=args.settle)
    report = evaluate_velocity(args.checkpoint, protocol, args.device, args.label)
    table = velocity_table(report)
    _print_report(write_report(_out_dir(args, args.checkpoint[0]), args.name, report, table, TABLE_TITLE), table)


def _terrain(args: argparse.Namespace) -> None:
    from slr_warp.evaluation.reporting import write_report
    from slr_warp.evaluation.terrain_eval import TerrainProtocol, evaluate_terrain, terrain_table
    from slr_warp.evaluation.terrain_suite import parse_track

    specs = [parse_track(text) for text in args.track] if args.track else None
    protocol = TerrainProtocol(trials=args.trials, speed=args.speed, time_limit_s=args.time_limit,
                               spawn_offset=args.spawn_offset, horizontal_scale=args.horizontal_scale, seed=args.seed)
    report = evaluate_terrain(args.checkpoint, protocol, specs, args.device, args.label)
    table = terrain_table(report)
    _print_report(write_report(_out_dir(args, args.checkpoint), args.name, report, table, "Terrain tests"), table)


def _latent(args: argparse.Namespace) -> None:
    from slr_warp.evaluation.latent import LatentProtocol, analyse_latent

    protocol = LatentProtocol(num_envs=args.num_envs, speed=args.speed, time_limit_s=args.time_limit,
                              max_points=args.max_points, perplexity=args.perplexity, seed=args.seed)
    out_dir = _out_dir(args, args.checkpoint)
    summary = analyse_latent(args.checkpoint, protocol, out_dir, args.device, args.label, args.name)
    (out_dir / f"{args.name}.json").write_text(json.dumps(summary, indent=2) + "\n")
    _print_report({"png": Path(summary["png"]), "npz": Path(summary["npz"]), "json": out_dir / f"{args.name}.json"})


def _curves(args: argparse.Namespace) -> None:
    from slr_warp.evaluation.curves import DEFAULT_TAGS, parse_run_argument, plot_curves, read_run

    tags = tuple(args.tags) if args.tags else DEFAULT_TAGS
    out = Path(args.out)
    runs = []
    for text in args.runs:
        label, path = parse_run_argument(text)
        runs.append(read_run(path, tags, label))
    logged = {tag for run in runs for tag in run.series}
    missing = [tag for tag in tags if tag not in logged]
    if missing and (args.tags or len(missing) == len(tags)):  # a default tag a run does not log (a plane run's
        # terrain level) is left out of the plot; one asked for by name is an error
        raise ValueError(f"--tags: no run logged {', '.join(missing)} (TensorBoard tags such as "
                              f"{', '.join(DEFAULT_TAGS)})")
    summary = plot_curves(runs, out, tags, window=args.smooth)
    out.with_suffix(".json").write_text(json.dumps(summary, indent=2) + "\n")
    _print_report({"png": out, "json": out.with_suffix(".json")})


def _export(args: argparse.Namespace) -> None:
    from slr_warp.evaluation.loading import load_policy
    from slr_warp.export import export_policy

    policy, cfg = load_policy(args.checkpoint, "cpu")
    out_dir = Path(args.out_dir) if args.out_dir else Path(args.checkpoint).resolve().parent / "exported"
    _print_report(export_policy(policy, cfg.env, out_dir, args.name, raw_actions=args.raw_actions))


def _play(args: argparse.Namespace) -> None:
    from slr_warp.evaluation.play import DEFAULT_SCRIPT, parse_segment, record_usd

    script = tuple(parse_segment(text) for text in args.command) if args.command else DEFAULT_SCRIPT
    out = Path(args.out) if args.out else Path(args.policy).resolve().parent / "play.usda"
    summary = record_usd(args.policy, out, script, args.num_envs, args.terrain, args.device, args.seed, args.spacing)
    print(f"recorded {summary['frames']} frames at {summary['fps']} fps, falls per robot {summary['falls']}")
    _print_report({"usd": out})


def _video(args: argparse.Namespace) -> None:
    from slr_warp.evaluation.play import DEFAULT_SCRIPT, parse_segment
    from slr_warp.evaluation.terrain_suite import parse_track
    from slr_warp.evaluation.video import VideoProtocol, record_video

    script = tuple(parse_segment(text) for text in args.command) if args.command else DEFAULT_SCRIPT
    out = Path(args.out) if args.out else Path(args.policy).resolve().parent / "walk.mp4"
    tracks = [parse_track(text) for text in args.track] if args.track else None
    robots = args.robots or (len(tracks) if tracks else 1)
    protocol = VideoProtocol(robots=robots, width=args.width, height=args.height, fps=args.fps)
    summary = record_video(args.policy, out, script, protocol, _video_terrain(args), args.device, args.seed, tracks)
    print(f"wrote {summary['frames']} frames at {summary['fps']:g} fps ({summary['size'][0]} x {summary['size'][1]} px), "
          f"falls per robot {summary['falls']}, base moved {', '.join(f'{m:.2f}' for m in summary['base_moved_m'])} m")
    _print_report({"video": out})


def _sim2sim(args: argparse.Namespace) -> None:
    from slr_warp.evaluation.loading import EvaluationError, is_torchscript
    from slr_warp.evaluation.sim2sim import Sim2SimProtocol, run_sim2sim

    command = _sim2sim_command(args.command)
    path = Path(args.policy)
    metadata = args.metadata
    if path.suffix != ".onnx":
        if is_torchscript(path):
            raise EvaluationError(f"'{path}' is TorchScript: pass the .onnx exported beside it")
        from slr_warp.evaluation.loading import load_policy
        from slr_warp.export import export_policy

        policy, cfg = load_policy(path, "cpu")
        exported = export_policy(policy, cfg.env, Path(args.out_dir or path.resolve().parent / "exported"))
        path, metadata = exported["onnx"], exported["metadata"]
    elif not Path(metadata or path.with_suffix(".json")).is_file():
        raise EvaluationError(
            f"no metadata JSON for '{path}': pass --metadata or keep the exported policy.json beside it"
        )
    result = run_sim2sim(path, Sim2SimProtocol(command=command, duration_s=args.duration), metadata)
    out_dir = Path(args.out_dir) if args.out_dir else path.resolve().parent
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / "sim2sim.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    verdict = "walks" if result["walks"] else ("fell" if result["fell"] else "does not walk far enough")
    print(f"MuJoCo: {verdict}; {result['distance_along_command_m']:.2f} m along the command "
          f"(commanded {result['commanded_distance_m']:.2f} m) in {result['elapsed_s']:.1f} s")
    _print_report({"json": out})


def _sim2sim_command(text: str) -> tuple[float, float, float]:
    """``--command VX,VY,YAW`` -> three finite floats (ValueError names the flag)."""
    try:
        command = tuple(float(x) for x in text.split(","))
    except ValueError:
        command = ()
    if len(command) != 3 or not all(math.isfinite(x) for x in command):
        raise ValueError(f"--command {text!r}: expected three finite numbers VX,VY,YAW (e.g. 0.5,0,0)")
    return command


COMMANDS = {"velocity": _velocity, "terrain": _terrain, "latent": _latent, "curves": _curves,
            "export": _export, "play": _play, "video": _video, "sim2sim": _sim2sim}


def _input_errors() -> tuple[type[BaseException], ...]:
    """What a subcommand raises for bad input: the project's errors are ValueErrors (a bad
    checkpoint, terrain, track or policy file) except the device's."""
    from slr_warp.envs.device import DeviceError

    return (ValueError, FileNotFoundError, DeviceError)


# option -> rule (see slr_warp.cli.checks), for whichever subcommand has it
NUMBER_RULES = {
    "num_envs": ">=1", "commands_per_env": ">=1", "hold": ">0", "settle": ">=0", "ranges": ">0", "trials": ">=1",
    "speed": ">0", "time_limit": ">0", "spawn_offset": ">=0", "horizontal_scale": ">0", "max_points": ">=1",
    "perplexity": ">0", "smooth": ">=1", "spacing": ">0", "duration": ">0", "robots": ">=1", "width": ">=16",
    "height": ">=16", "fps": ">=1",
}


def _inputs(paths: str | list[str], what: str) -> dict[str, str]:
    """One positional input or several ("checkpoint #2") as {name in messages: path}."""
    if isinstance(paths, str):
        return {what: paths}
    return {f"{what} #{i + 1}" if len(paths) > 1 else what: path for i, path in enumerate(paths)}


def _velocity_problems(args: argparse.Namespace) -> list[str]:
    problems = _checkpoint_problems(args)
    if args.settle >= args.hold:  # both already known to be finite
        problems.append(f"--settle ({args.settle}) must be shorter than --hold ({args.hold})")
    return problems


def _checkpoint_problems(args: argparse.Namespace) -> list[str]:
    from slr_warp.cli.checks import input_problems

    return input_problems(_inputs(args.checkpoint, "checkpoint"), want="torch file")


def _terrain_problems(args: argparse.Namespace) -> list[str]:
    from slr_warp.evaluation.terrain_suite import parse_track

    problems = _checkpoint_problems(args)
    for text in args.track or ():
        try:
            parse_track(text)
        except ValueError as exc:
            problems.append(str(exc))
    return problems


def _curves_problems(args: argparse.Namespace) -> list[str]:
    from slr_warp.cli.checks import input_problems
    from slr_warp.evaluation.curves import parse_run_argument

    runs = {}
    for i, text in enumerate(args.runs):
        label, path = parse_run_argument(text)
        runs[f"run folder #{i + 1}" + (f" ({label})" if label else "")] = path  # one entry per argument
    problems = input_problems(runs, want="folder")
    if Path(args.out).suffix.lower() != ".png":
        problems.append(f"--out {args.out!r}: the plot is a PNG, give a path ending in .png")
    return problems


def _rollout_problems(args: argparse.Namespace, suffixes: tuple[str, ...], what: str, terrain: str) -> list[str]:
    """The checks of ``play`` and ``video``: the policy file, ``--out``'s suffix, the terrain, the
    command segments."""
    from slr_warp.cli.checks import input_problems
    from slr_warp.evaluation.command_script import parse_segment
    from slr_warp.terrains.config import spec_problem

    problems = input_problems({"policy file": args.policy}, want="torch file")
    if args.out and not args.out.lower().endswith(suffixes):
        ending = ", ".join(suffixes[:-1]) + " or " + suffixes[-1]
        problems.append(f"--out {args.out!r}: {what}, give a path ending in {ending}")
    if terrain != "tests" and (terrain_problem := spec_problem(terrain)):
        problems.append(f"{terrain_problem} (or tests: the terrain-test tracks)")
    for text in args.command or ():
        try:
            parse_segment(text)
        except ValueError as exc:
            problems.append(f"--command: {exc}")
    return problems


def _play_problems(args: argparse.Namespace) -> list[str]:
    return _rollout_problems(args, (".usda", ".usdc", ".usd"), "the recording is a USD file", args.terrain)


def _video_terrain(args: argparse.Namespace) -> str:
    """``--terrain``, ``tests`` where tracks are given, ``plane`` by default."""
    return "tests" if args.track else args.terrain or "plane"


def _video_problems(args: argparse.Namespace) -> list[str]:
    from slr_warp.evaluation.terrain_suite import parse_track

    problems = _rollout_problems(args, (".mp4", ".gif"), "the video is written as .mp4 or .gif", _video_terrain(args))
    if not args.track:
        return problems
    if args.terrain not in (None, "tests"):
        problems.append(f"--track lays the terrain-test tracks: leave out --terrain {args.terrain} (or give tests)")
    for text in args.track:
        try:
            parse_track(text)
        except ValueError as exc:
            problems.append(f"--track: {exc}")
    if args.robots is not None and args.robots % len(args.track):
        problems.append(f"--robots {args.robots}: the robots are shared out evenly over the {len(args.track)} "
                        "tracks, give a multiple of their number")
    return problems


def _sim2sim_problems(args: argparse.Namespace) -> list[str]:
    from slr_warp.cli.checks import input_problems

    problems = input_problems({"policy file": args.policy, "--metadata": args.metadata})
    try:
        _sim2sim_command(args.command)
    except ValueError as exc:
        problems.append(str(exc))
    return problems


# subcommand -> the checks of its inputs and option values
INPUT_CHECKS = {"velocity": _velocity_problems, "terrain": _terrain_problems, "latent": _checkpoint_problems,
                "export": _checkpoint_problems, "curves": _curves_problems, "play": _play_problems,
                "video": _video_problems, "sim2sim": _sim2sim_problems}


def _input_problems(args: argparse.Namespace) -> list[str]:
    """What is wrong with the command line before any work: numbers out of range, then inputs that
    are not there and option values that cannot be read, then output folders that cannot be
    written (tested without leaving folders behind)."""
    from slr_warp.cli.checks import number_problems, output_problems

    values = {"--" + name.replace("_", "-"): (getattr(args, name), rule)
              for name, rule in NUMBER_RULES.items() if hasattr(args, name)}
    problems = number_problems(values)
    if not problems:
        problems = INPUT_CHECKS[args.subcommand](args)
    if problems:
        return problems
    out = getattr(args, "out", None)
    return output_problems({"--out-dir": getattr(args, "out_dir", None),
                            "--out": str(Path(out).resolve().parent) if out else None}, keep=False)


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run one subcommand; 0 on success, 2 on bad input."""
    try:
        parser = build_parser()
        args, extra = parser.parse_known_args(argv)
        if extra:
            parser.subcommands[args.subcommand].error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)
    problems = _input_problems(args)
    if problems:
        for problem in problems:
            print(f"error: {problem}", file=sys.stderr)
        return 2
    if not args.verbose and args.subcommand != "curves":  # curves reads logs only
        from slr_warp.envs.device import hide_warp_messages

        hide_warp_messages()
    from slr_warp.evaluation.progress import show_progress

    show_progress()
    errors = _input_errors()
    try:
        if hasattr(args, "device"):
            from slr_warp.envs.device import resolve_device

            args.device = resolve_device(args.device)
        COMMANDS[args.subcommand](args)
    except errors as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

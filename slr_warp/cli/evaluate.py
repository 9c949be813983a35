"""``python -m slr_warp.cli.evaluate`` / ``slr-eval``: evaluate, plot, export and play trained policies.

Subcommands: ``velocity`` (LVTE/AVTE, paper Table 1), ``terrain`` (stairs, steps, slopes, curb,
rough ground), ``latent`` (t-SNE of z on the analysis course), ``curves`` (training curves from
TensorBoard logs), ``export`` (TorchScript + ONNX + JSON), ``import`` (a policy trained in
legged_gym-style code, as a training checkpoint), ``play`` (USD recording), ``video`` (MP4/GIF) and
``sim2sim`` (the ONNX policy in plain MuJoCo). Bad input exits with status 2 and a message,
before any work (``eval_checks``). A subcommand replaces only files it wrote itself, and its
outputs appear together once it has finished (:mod:`slr_warp.outputs`); a stop signal leaves
them as they were ("stopped", status 130 / 143).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from slr_warp.cli.eval_checks import export_dir, export_files, out_dir, sim2sim_command, video_robots, video_terrain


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

    im = sub.add_parser("import", help="a policy trained in legged_gym-style code (TorchScript actor + encoder) "
                                       "as a training checkpoint of this project", allow_abbrev=False)
    im.add_argument("format", choices=["legged-gym"], help="the trainer's export format")
    im.add_argument("policy", help="the actor, (latent + 45) -> 12 values, e.g. the SLR release's policy.jit")
    im.add_argument("encoder", help="the history encoder, (10 x 45) -> latent, e.g. encoder.jit")
    im.add_argument("--out", required=True, help="checkpoint to write (.pt)")
    im.add_argument("--convention", default="slr-go2",
                    help="how the files read their inputs (joint order, layout, scales, control; default: slr-go2, "
                         "the SLR authors' Go2 release)")
    im.add_argument("--action-std", type=float, default=0.3,
                    help="exploration std for training on from the checkpoint (not in the files; default 0.3)")
    im.add_argument("--seed", type=int, default=1, help="seeds the fresh critic and transition model")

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


def _report(args: argparse.Namespace, staged, folder: Path, report: dict, table: str, title: str) -> dict:
    """Write ``report`` as ``NAME.json`` and ``table`` as ``NAME.md`` (under ``title``) for ``folder``."""
    from slr_warp.evaluation.reporting import write_report

    write_report(staged.folder(folder), args.name, report, table, title)
    return {"table": table, "json": folder / f"{args.name}.json", "markdown": folder / f"{args.name}.md"}


def _velocity(args: argparse.Namespace, staged) -> dict:
    from slr_warp.evaluation.velocity import TABLE_TITLE, VelocityProtocol, evaluate_velocity, velocity_table

    protocol = VelocityProtocol(num_envs=args.num_envs, ranges=tuple(args.ranges), seeds=tuple(args.seeds),
                                commands_per_env=args.commands_per_env, hold_s=args.hold, settle_s=args.settle)
    report = evaluate_velocity(args.checkpoint, protocol, args.device, args.label)
    return _report(args, staged, out_dir(args, args.checkpoint[0]), report, velocity_table(report), TABLE_TITLE)


def _terrain(args: argparse.Namespace, staged) -> dict:
    from slr_warp.evaluation.terrain_eval import TerrainProtocol, evaluate_terrain, terrain_table
    from slr_warp.evaluation.terrain_suite import parse_track

    specs = [parse_track(text) for text in args.track] if args.track else None
    protocol = TerrainProtocol(trials=args.trials, speed=args.speed, time_limit_s=args.time_limit,
                               spawn_offset=args.spawn_offset, horizontal_scale=args.horizontal_scale, seed=args.seed)
    report = evaluate_terrain(args.checkpoint, protocol, specs, args.device, args.label)
    return _report(args, staged, out_dir(args, args.checkpoint), report, terrain_table(report), "Terrain tests")


def _latent(args: argparse.Namespace, staged) -> dict:
    from slr_warp.evaluation.latent import LatentProtocol, analyse_latent

    protocol = LatentProtocol(num_envs=args.num_envs, speed=args.speed, time_limit_s=args.time_limit,
                              max_points=args.max_points, perplexity=args.perplexity, seed=args.seed)
    folder = out_dir(args, args.checkpoint)
    summary = analyse_latent(args.checkpoint, protocol, staged.folder(folder), args.device, args.label, args.name)
    summary.update(png=str(folder / f"{args.name}.png"), npz=str(folder / f"{args.name}.npz"))  # where they go
    staged.path(folder / f"{args.name}.json").write_text(json.dumps(summary, indent=2) + "\n")
    return {"png": folder / f"{args.name}.png", "npz": folder / f"{args.name}.npz", "json": folder / f"{args.name}.json"}


def _curves(args: argparse.Namespace, staged) -> dict:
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
    summary = plot_curves(runs, staged.path(out), tags, window=args.smooth)
    staged.path(out.with_suffix(".json")).write_text(json.dumps(summary, indent=2) + "\n")
    return {"png": out, "json": out.with_suffix(".json")}


def _export(args: argparse.Namespace, staged) -> dict:
    from slr_warp.evaluation.loading import load_policy
    from slr_warp.export import export_policy

    policy, cfg = load_policy(args.checkpoint, "cpu")
    folder = export_dir(args, args.checkpoint)
    export_policy(policy, cfg.env, staged.folder(folder), args.name, raw_actions=args.raw_actions)
    return export_files(folder, args.name)


def _import(args: argparse.Namespace, staged) -> dict:
    from slr_warp.legged_gym import CONVENTIONS, import_legged_gym
    from slr_warp.runners import checkpoint as ckpt

    payload = import_legged_gym(args.policy, args.encoder, CONVENTIONS[args.convention],
                                action_std=args.action_std, seed=args.seed)
    ckpt.write_atomic(staged.path(args.out), payload)
    flags = json.loads(payload["imported"])["train_flags"]
    print(f"imported {args.policy} + {args.encoder} (convention {args.convention}) as an SLR checkpoint; "
          f"train on from it with: python train_slr.py --resume {args.out} {flags}")
    return {"checkpoint": Path(args.out)}


def _play(args: argparse.Namespace, staged) -> dict:
    from slr_warp.evaluation.play import DEFAULT_SCRIPT, parse_segment, record_usd

    script = tuple(parse_segment(text) for text in args.command) if args.command else DEFAULT_SCRIPT
    (out,) = staged.files
    summary = record_usd(args.policy, staged.path(out), script, args.num_envs, args.terrain, args.device, args.seed,
                         args.spacing)
    print(f"recorded {summary['frames']} frames at {summary['fps']} fps, falls per robot {summary['falls']}")
    return {"usd": out}


def _video(args: argparse.Namespace, staged) -> dict:
    from slr_warp.evaluation.play import DEFAULT_SCRIPT, parse_segment
    from slr_warp.evaluation.terrain_suite import parse_track
    from slr_warp.evaluation.video import VideoProtocol, record_video

    script = tuple(parse_segment(text) for text in args.command) if args.command else DEFAULT_SCRIPT
    (out,) = staged.files
    tracks = [parse_track(text) for text in args.track] if args.track else None
    protocol = VideoProtocol(robots=video_robots(args), width=args.width, height=args.height, fps=args.fps)
    summary = record_video(args.policy, staged.path(out), script, protocol, video_terrain(args), args.device,
                           args.seed, tracks)
    print(f"wrote {summary['frames']} frames at {summary['fps']:g} fps ({summary['size'][0]} x {summary['size'][1]} px), "
          f"falls per robot {summary['falls']}, base moved {', '.join(f'{m:.2f}' for m in summary['base_moved_m'])} m")
    return {"video": out}


def _sim2sim(args: argparse.Namespace, staged) -> dict:
    from slr_warp.evaluation.loading import EvaluationError, is_torchscript
    from slr_warp.evaluation.sim2sim import Sim2SimProtocol, run_sim2sim

    command = sim2sim_command(args.command)
    path = Path(args.policy)
    metadata = args.metadata
    folder = Path(args.out_dir) if args.out_dir else path.resolve().parent
    if path.suffix != ".onnx":
        if is_torchscript(path):
            raise EvaluationError(f"'{path}' is TorchScript: pass the .onnx exported beside it")
        from slr_warp.evaluation.loading import load_policy
        from slr_warp.export import export_policy

        policy, cfg = load_policy(path, "cpu")
        folder = export_dir(args, path)
        exported = export_policy(policy, cfg.env, staged.folder(folder))
        path, metadata = exported["onnx"], exported["metadata"]
    elif not Path(metadata or path.with_suffix(".json")).is_file():
        raise EvaluationError(
            f"no metadata JSON for '{path}': pass --metadata or keep the exported policy.json beside it"
        )
    result = run_sim2sim(path, Sim2SimProtocol(command=command, duration_s=args.duration), metadata)
    staged.path(folder / "sim2sim.json").write_text(json.dumps(result, indent=2) + "\n")
    verdict = "walks" if result["walks"] else ("fell" if result["fell"] else "does not walk far enough")
    print(f"MuJoCo: {verdict}; {result['distance_along_command_m']:.2f} m along the command "
          f"(commanded {result['commanded_distance_m']:.2f} m) in {result['elapsed_s']:.1f} s")
    return {"json": folder / "sim2sim.json"}


COMMANDS = {"velocity": _velocity, "terrain": _terrain, "latent": _latent, "curves": _curves,
            "export": _export, "import": _import, "play": _play, "video": _video, "sim2sim": _sim2sim}
"""subcommand -> its work: (args, the staged outputs) -> what to print (a table, then kind -> path)."""


def _input_errors() -> tuple[type[BaseException], ...]:
    """What a subcommand raises for bad input: the project's errors are ValueErrors (a bad
    checkpoint, terrain, track or policy file) except the device's."""
    from slr_warp.envs.device import DeviceError

    return (ValueError, FileNotFoundError, DeviceError)


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run one subcommand; 0 on success, 2 on bad input, 130 / 143 when stopped."""
    try:
        parser = build_parser()
        args, extra = parser.parse_known_args(argv)
        if extra:
            parser.subcommands[args.subcommand].error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)
    from slr_warp.signals import run_command

    return run_command(lambda stop: _evaluate(args), "slr-eval")


def _error(problems: list[str]) -> int:
    for problem in problems:
        print(f"error: {problem}", file=sys.stderr)
    return 2


def _evaluate(args: argparse.Namespace) -> int:
    from slr_warp.cli.eval_checks import input_problems, memory_problems, outputs

    problems = input_problems(args)
    if problems:
        return _error(problems)
    if not args.verbose and args.subcommand != "curves":  # curves reads logs only
        from slr_warp.envs.device import hide_warp_messages

        hide_warp_messages()
    from slr_warp.evaluation.progress import show_progress
    from slr_warp.outputs import Staged

    show_progress()
    try:
        if hasattr(args, "device"):
            from slr_warp.envs.device import resolve_device

            args.device = resolve_device(args.device)
            problems = memory_problems(args, args.device)
            if problems:
                return _error(problems)
        with Staged(outputs(args)) as staged:
            shown = COMMANDS[args.subcommand](args, staged)
    except _input_errors() as exc:
        return _error([str(exc)])
    except OSError as exc:  # a full disk while the outputs were written
        print(f"error: {exc}", file=sys.stderr)
        return 1
    table = shown.pop("table", None)
    if table:
        print(table)
    for kind, path in shown.items():
        print(f"{kind}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

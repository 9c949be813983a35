"""``slr-eval``'s checks, all before any work: numbers, inputs, the files each subcommand writes
and whether it may replace them, and the memory the rollout needs."""

from __future__ import annotations

import argparse
import json
import math
import struct
import zipfile
from pathlib import Path

# option -> rule (see slr_warp.checks), for whichever subcommand has it
NUMBER_RULES = {
    "num_envs": ">=1", "commands_per_env": ">=1", "hold": ">0", "settle": ">=0", "ranges": ">0", "trials": ">=1",
    "speed": ">0", "time_limit": ">0", "spawn_offset": ">=0", "horizontal_scale": ">0", "max_points": ">=1",
    "perplexity": ">0", "smooth": ">=1", "spacing": ">0", "duration": ">0", "robots": ">=1", "width": ">=16",
    "height": ">=16", "fps": ">=1", "action_std": ">0",
}
VIDEO_TILE_MAX = (3840, 2160)
"""The largest picture of one robot [px], 4K UHD: the video holds every frame in memory until it is
written (``evaluation/video.py``), 24.9 MB a 4K frame, 7.5 GB for the default script's 12 s at 25 fps."""


def out_dir(args: argparse.Namespace, source: str, default: str = "eval") -> Path:
    return Path(args.out_dir) if args.out_dir else Path(source).resolve().parent / default


def export_dir(args: argparse.Namespace, source: str) -> Path:
    return Path(args.out_dir) if args.out_dir else Path(source).resolve().parent / "exported"


def export_files(folder: Path, name: str = "policy") -> dict[str, Path]:
    """What ``export_policy`` writes into ``folder`` (kind -> path)."""
    return {"torchscript": folder / f"{name}.pt", "onnx": folder / f"{name}.onnx", "metadata": folder / f"{name}.json"}


def outputs(args: argparse.Namespace) -> dict[Path, str]:
    """Every file the subcommand writes -> the command that writes it (``slr-eval SUBCOMMAND``)."""
    sub, writer = args.subcommand, f"slr-eval {args.subcommand}"
    if sub in ("velocity", "terrain"):
        folder = out_dir(args, args.checkpoint[0] if sub == "velocity" else args.checkpoint)
        return {folder / f"{args.name}{suffix}": writer for suffix in (".json", ".md")}
    if sub == "latent":
        folder = out_dir(args, args.checkpoint)
        return {folder / f"{args.name}{suffix}": writer for suffix in (".png", ".npz", ".json")}
    if sub == "curves":
        return {Path(args.out): writer, Path(args.out).with_suffix(".json"): writer}
    if sub == "export":
        return {path: writer for path in export_files(export_dir(args, args.checkpoint), args.name).values()}
    if sub == "import":
        return {Path(args.out): writer}
    if sub == "play":
        return {Path(args.out) if args.out else Path(args.policy).resolve().parent / "play.usda": writer}
    if sub == "video":
        return {Path(args.out) if args.out else Path(args.policy).resolve().parent / "walk.mp4": writer}
    # sim2sim: a checkpoint is exported first (the files export writes), then the result
    files = {}
    folder = Path(args.out_dir) if args.out_dir else Path(args.policy).resolve().parent
    if Path(args.policy).suffix != ".onnx":
        folder = export_dir(args, args.policy)
        files = {path: "slr-eval export" for path in export_files(folder).values()}
    return {**files, folder / "sim2sim.json": writer}


def _inputs(paths: str | list[str], what: str) -> dict[str, str]:
    """One positional input or several ("checkpoint #2") as {name in messages: path}."""
    if isinstance(paths, str):
        return {what: paths}
    return {f"{what} #{i + 1}" if len(paths) > 1 else what: path for i, path in enumerate(paths)}


def sources(args: argparse.Namespace) -> list[str]:
    """The checkpoints or policy files the subcommand reads."""
    if args.subcommand == "curves":
        return []
    if args.subcommand == "velocity":
        return list(args.checkpoint)
    if args.subcommand == "import":  # TorchScript files, read by the importer
        return []
    return [getattr(args, "checkpoint", None) or args.policy]


def _readable(paths) -> list[str]:
    """Each training checkpoint among ``paths`` read whole (checksums, finite weights, its config),
    before any work; exported TorchScript and ONNX policies are left to their loaders."""
    from slr_warp.evaluation.loading import EvaluationError, is_torchscript, read_checkpoint

    problems = []
    for path in paths:
        if zipfile.is_zipfile(path) and not is_torchscript(path):
            try:
                read_checkpoint(path)
            except EvaluationError as exc:
                problems.append(str(exc))
    return problems


def _checkpoint_problems(args: argparse.Namespace) -> list[str]:
    from slr_warp.checks import input_problems

    return input_problems(_inputs(args.checkpoint, "checkpoint"), want="torch file")


def _velocity_problems(args: argparse.Namespace) -> list[str]:
    problems = _checkpoint_problems(args)
    if args.settle >= args.hold:  # both already known to be finite
        problems.append(f"--settle ({args.settle}) must be shorter than --hold ({args.hold})")
    return problems


def _terrain_problems(args: argparse.Namespace) -> list[str]:
    from slr_warp.evaluation.terrain_suite import track_problems

    return _checkpoint_problems(args) + track_problems(args.track or ())


def damaged_event_record(path: Path) -> str | None:
    """Where TensorBoard event file ``path`` fails a record's CRC-32C, or None. A record cut short
    at the end (a run still writing, or killed) is no damage: the reader stops there."""
    from tensorboard.compat.tensorflow_stub.pywrap_tensorflow import masked_crc32c

    data = path.read_bytes()
    offset, index = 0, 0
    while offset + 12 <= len(data):
        (length,), (crc,) = struct.unpack_from("<Q", data, offset), struct.unpack_from("<I", data, offset + 8)
        if masked_crc32c(data[offset:offset + 8]) != crc:
            return f"record {index} at byte {offset} (its length fails its checksum)"
        end = offset + 12 + length + 4
        if end > len(data):
            return None
        (stored,) = struct.unpack_from("<I", data, end - 4)
        if masked_crc32c(data[offset + 12:end - 4]) != stored:
            return f"record {index} at byte {offset} (its contents fail their checksum)"
        offset, index = end, index + 1
    return None


def _curves_problems(args: argparse.Namespace) -> list[str]:
    from slr_warp.checks import input_problems
    from slr_warp.evaluation.curves import parse_run_argument

    runs = {}
    for i, text in enumerate(args.runs):
        label, path = parse_run_argument(text)
        runs[f"run folder #{i + 1}" + (f" ({label})" if label else "")] = path  # one entry per argument
    problems = input_problems(runs, want="folder")
    if Path(args.out).suffix.lower() != ".png":
        problems.append(f"--out {args.out!r}: the plot is a PNG, give a path ending in .png")
    if not problems:  # a damaged event file reads as an empty one: say so rather than blame --tags
        for what, folder in runs.items():
            for events in sorted(Path(folder).glob("events.out.tfevents.*")):
                where = damaged_event_record(events)
                if where:
                    problems.append(f"{what}: the event file {events.name} is damaged at {where}; TensorBoard reads "
                                    "nothing from there on: copy it again from the run, or leave the run out")
    return problems


def _rollout_problems(args: argparse.Namespace, suffixes: tuple[str, ...], what: str, terrain: str) -> list[str]:
    """The checks of ``play`` and ``video``: the policy file, ``--out``'s suffix, the terrain, the
    command segments."""
    from slr_warp.checks import input_problems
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


def video_terrain(args: argparse.Namespace) -> str:
    """``--terrain``, ``tests`` where tracks are given, ``plane`` by default."""
    return "tests" if args.track else args.terrain or "plane"


def video_robots(args: argparse.Namespace) -> int:
    """``--robots``, by default 1, or one per ``--track``."""
    return args.robots or (len(args.track) if args.track else 1)


def _track_problems(args: argparse.Namespace) -> list[str]:
    from slr_warp.evaluation.terrain_suite import track_problems

    if not args.track:
        return []
    problems = []
    if args.terrain not in (None, "tests"):
        problems.append(f"--track lays the terrain-test tracks: leave out --terrain {args.terrain} (or give tests)")
    problems += [f"--track: {problem}" for problem in track_problems(args.track)]
    if args.robots is not None and args.robots % len(args.track):
        problems.append(f"--robots {args.robots}: the robots are shared out evenly over the {len(args.track)} "
                        "tracks, give a multiple of their number")
    return problems


def _video_problems(args: argparse.Namespace) -> list[str]:
    problems = [f"--{flag} {value} is larger than the {limit} px a robot's picture can have (4K UHD, "
                f"{VIDEO_TILE_MAX[0]} x {VIDEO_TILE_MAX[1]} px: every frame is held in memory): lower --{flag}"
                for flag, value, limit in (("width", args.width, VIDEO_TILE_MAX[0]), ("height", args.height, VIDEO_TILE_MAX[1]))
                if value > limit]
    return (problems + _rollout_problems(args, (".mp4", ".gif"), "the video is written as .mp4 or .gif",
                                         video_terrain(args)) + _track_problems(args))


def sim2sim_command(text: str) -> tuple[float, float, float]:
    """``--command VX,VY,YAW`` -> three finite floats (ValueError names the flag)."""
    try:
        command = tuple(float(x) for x in text.split(","))
    except ValueError:
        command = ()
    if len(command) != 3 or not all(math.isfinite(x) for x in command):
        raise ValueError(f"--command {text!r}: expected three finite numbers VX,VY,YAW (e.g. 0.5,0,0)")
    return command


def _sim2sim_problems(args: argparse.Namespace) -> list[str]:
    from slr_warp.checks import input_problems

    problems = input_problems({"policy file": args.policy, "--metadata": args.metadata})
    try:
        sim2sim_command(args.command)
    except ValueError as exc:
        problems.append(str(exc))
    return problems


def _import_problems(args: argparse.Namespace) -> list[str]:
    from slr_warp.checks import input_problems
    from slr_warp.legged_gym import CONVENTIONS

    problems = input_problems({"policy file": args.policy, "encoder file": args.encoder}, want="torch file")
    if args.convention not in CONVENTIONS:
        problems.append(f"--convention {args.convention!r}: choose one of {', '.join(CONVENTIONS)}")
    if Path(args.out).suffix != ".pt":
        problems.append(f"--out {args.out!r}: the checkpoint is a torch file, give a path ending in .pt")
    return problems


# subcommand -> the checks of its inputs and option values
INPUT_CHECKS = {"velocity": _velocity_problems, "terrain": _terrain_problems, "latent": _checkpoint_problems,
                "export": _checkpoint_problems, "curves": _curves_problems, "play": _play_problems,
                "video": _video_problems, "sim2sim": _sim2sim_problems, "import": _import_problems}


def input_problems(args: argparse.Namespace) -> list[str]:
    """What is wrong with the command line before any work, cheapest first: numbers out of range,
    inputs that are not there and option values that cannot be read, output folders that cannot
    be written (tested without leaving folders behind), outputs that are not this command's to
    replace, then the checkpoints read whole."""
    from slr_warp.checks import number_problems, output_problems
    from slr_warp.outputs import overwrite_problems

    values = {"--" + name.replace("_", "-"): (getattr(args, name), rule)
              for name, rule in NUMBER_RULES.items() if hasattr(args, name)}
    problems = number_problems(values) or INPUT_CHECKS[args.subcommand](args)
    if not problems:
        flag = "--out-dir" if hasattr(args, "out_dir") else "--out"
        folders = sorted({path.parent for path in outputs(args)})
        problems = output_problems({f"{flag}{f' #{i + 1}' if i else ''}": f for i, f in enumerate(folders)}, keep=False)
    return problems or overwrite_problems(outputs(args)) or _readable(sources(args))


def _rollout_envs(args: argparse.Namespace) -> int | None:
    """How many worlds the subcommand simulates, or None (no env)."""
    if args.subcommand == "terrain":
        from slr_warp.evaluation.terrain_suite import default_suite

        return args.trials * (len(args.track) if args.track else len(default_suite()))
    if args.subcommand == "video":
        return video_robots(args)
    return getattr(args, "num_envs", None) if args.subcommand in ("velocity", "latent", "play") else None


def memory_problems(args: argparse.Namespace, device: str) -> list[str]:
    """Whether the subcommand's envs and networks fit ``device`` (checked before they are built)."""
    n = _rollout_envs(args)
    if n is None:
        return []
    from slr_warp.evaluation.loading import is_torchscript, read_checkpoint
    from slr_warp.runners.config import train_config
    from slr_warp.runners.memory import memory_problem

    flag = {"video": "--robots", "terrain": "--trials x tracks"}.get(args.subcommand, "--num-envs")
    for source in sources(args):
        if is_torchscript(source):  # the exported history length, the smallest networks
            cfg = train_config("ppo")
            with zipfile.ZipFile(source) as archive:
                meta = next((n for n in archive.namelist() if n.endswith("extra/metadata.json")), None)
                if meta:
                    cfg.env.observations.history_length = int(json.loads(archive.read(meta))["history_length"])
        else:
            cfg = read_checkpoint(source)[1]
        problem = memory_problem(cfg, device, n, training=False, flag=flag)
        if problem:
            return [problem]
    return []

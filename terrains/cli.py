"""slr-terrain: generate a terrain and write it as USD (plus an optional mesh and PNG preview).

Examples::

    python -m slr_warp.terrains.cli terrain.usdc
    python -m slr_warp.terrains.cli --preset analysis course.usda --preview course.png
    python -m slr_warp.terrains.cli --levels 4 --columns 6 --types stairs_up=0.5,flat=0.5 \\
        --border 5 small.usda --mesh small.obj
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from dataclasses import replace
from pathlib import Path

from slr_warp.checks import output_file_problems
from slr_warp.outputs import Staged, overwrite_problems
from slr_warp.signals import run_command

from .config import GRID_TYPES, PRESETS, preset, validate_config
from .mesh import MESH_SUFFIXES, PREVIEW_SUFFIXES
from .usd_io import USD_SUFFIXES

# flag destination -> TerrainConfig field
_GRID_FLAGS = {"levels": "level_count", "columns": "column_count", "cell_size": "cell_size",
               "types": "type_shares", "platform_size": "platform_size"}
_COMMON_FLAGS = {"horizontal_scale": "horizontal_scale", "vertical_scale": "vertical_scale",
                 "border": "border_size", "seed": "seed"}


def parse_shares(text: str) -> dict[str, float]:
    """``"stairs_up=0.5,flat=0.5"`` -> {"stairs_up": 0.5, "flat": 0.5}; raises ValueError."""
    shares = {}
    for item in text.split(","):
        name, sep, value = item.strip().partition("=")
        if not sep:
            raise ValueError(f"--types entry {item!r} must look like NAME=SHARE (e.g. stairs_up=0.35)")
        name = name.strip()
        if name in shares:
            raise ValueError(f"--types names {name!r} twice")
        try:
            shares[name] = float(value)
        except ValueError:
            raise ValueError(f"--types share {value!r} of {name!r} is not a number") from None
    return shares


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="slr-terrain", description="Generate a legged_gym-style terrain and write it as USD.", allow_abbrev=False,
        epilog=f"terrain types: {', '.join(GRID_TYPES)}; presets: {', '.join(PRESETS)}")
    parser.add_argument("output", help="USD file to write (.usda text, .usdc or .usd binary)")
    parser.add_argument("--preset", default="rough", choices=sorted(PRESETS),
                        help="start from this configuration (default: rough, the paper's terrain)")
    parser.add_argument("--levels", type=int, help="number of difficulty levels (rows along x)")
    parser.add_argument("--columns", type=int, help="number of columns (along y)")
    parser.add_argument("--types", help="column shares per type, e.g. smooth_slope=0.1,stairs_up=0.9")
    parser.add_argument("--cell-size", type=float, help="cell side [m]")
    parser.add_argument("--platform-size", type=float, help="flat spawn platform side [m]")
    parser.add_argument("--horizontal-scale", type=float, help="sample spacing [m]")
    parser.add_argument("--vertical-scale", type=float, help="height rounding [m], 0 for none")
    parser.add_argument("--border", type=float, help="flat border width [m]")
    parser.add_argument("--seed", type=int, help="random seed")
    parser.add_argument("--mesh", help=f"also write the mesh ({', '.join(MESH_SUFFIXES)})")
    parser.add_argument("--preview", help="also write a PNG of the height map")
    return parser


def config_from_args(parser: argparse.ArgumentParser, args: argparse.Namespace):
    """The TerrainConfig the flags describe; bad flags end in ``parser.error`` (exit code 2)."""
    cfg = preset(args.preset)
    changes = {}
    for flag, name in {**_GRID_FLAGS, **_COMMON_FLAGS}.items():
        value = getattr(args, flag)
        if value is None:
            continue
        if cfg.layout != "grid" and flag in _GRID_FLAGS:
            parser.error(f"--{flag.replace('_', '-')} applies to grid presets, not {args.preset!r}")
        if flag == "types":
            try:
                value = parse_shares(value)
            except ValueError as error:
                parser.error(str(error))
        changes[name] = value
    cfg = replace(cfg, **changes)
    try:
        validate_config(cfg)
    except ValueError as error:
        flags = [f"--{flag.replace('_', '-')}" for flag, name in {**_GRID_FLAGS, **_COMMON_FLAGS}.items()
                 if re.search(rf"\b{name}\b", str(error))]  # the config field names in the message, as flags
        parser.error(f"{error} (set by {', '.join(flags)})" if flags else str(error))
    return cfg


def _check_suffix(parser, path: str | None, suffixes: tuple[str, ...], what: str) -> None:
    if path is not None and not path.lower().endswith(suffixes):
        parser.error(f"{what} {path!r} must end in one of {', '.join(suffixes)}")


def main(argv: list[str] | None = None) -> int:
    return run_command(lambda stop: _main(argv), "slr-terrain")


def _main(argv: list[str] | None) -> int:
    from .generator import generate_terrain
    from .mesh import export_mesh, save_preview
    from .usd_io import write_terrain_usd

    parser = build_parser()
    args = parser.parse_args(argv)
    _check_suffix(parser, args.output, USD_SUFFIXES, "output")
    _check_suffix(parser, args.mesh, MESH_SUFFIXES, "--mesh")
    _check_suffix(parser, args.preview, PREVIEW_SUFFIXES, "--preview")
    if args.seed is not None and not 0 <= args.seed < 2**32:
        parser.error(f"--seed must be in [0, 2**32), got {args.seed}")
    cfg = config_from_args(parser, args)
    outputs = {flag: Path(path) for flag, path in (("output", args.output), ("--mesh", args.mesh),
                                                   ("--preview", args.preview)) if path}
    problems = output_file_problems(outputs, keep=False)
    files = {path.resolve(): "slr-terrain" for path in outputs.values()}
    problems = problems or overwrite_problems(files)  # only a file this command wrote is replaced
    if problems:
        parser.error(problems[0])

    start = time.perf_counter()
    terrain = generate_terrain(cfg)
    ny, nx = terrain.heights.shape
    x0, y0, x1, y1 = terrain.extent
    print(f"terrain: {terrain.level_count} x {terrain.column_count} cells (levels x columns), {nx} x {ny} samples, "
          f"x [{x0:g}, {x1:g}] m, y [{y0:g}, {y1:g}] m, z [{terrain.heights.min():.3f}, "
          f"{terrain.heights.max():.3f}] m ({time.perf_counter() - start:.1f} s)")
    with Staged(files) as staged:  # the files appear together once all are written
        write_terrain_usd(terrain, staged.path(outputs["output"].resolve()))
        if args.mesh:
            export_mesh(terrain, staged.path(outputs["--mesh"].resolve()))
        if args.preview:
            save_preview(terrain, staged.path(outputs["--preview"].resolve()))
    for path in outputs.values():
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The package's shape: where imports may point, no import cycle, no module too long."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"slr_warp": ROOT / "slr_warp", "slr_warp.kernels": ROOT / "kernels", "slr_warp.terrains": ROOT / "terrains"}


def modules() -> dict[str, Path]:
    out = {}
    for package, folder in FOLDERS.items():
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out[".".join([package, *parts])] = path
    return out


def imports(name: str, path: Path, known: set[str], module_level_only: bool) -> set[str]:
    """Project modules that ``name`` imports (at module level only, if asked)."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    nodes = tree.body if module_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


BASE = ("slr_warp.checks", "slr_warp.signals", "slr_warp.outputs", "slr_warp.config_fields", "slr_warp.paths")
"""Modules below everything else: they import nothing of the project, and anything may import them."""


def test_base_modules_import_nothing_of_the_project():
    mods = modules()
    for name in BASE:
        bad = imports(name, mods[name], set(mods), module_level_only=False) - {"slr_warp"}
        assert not bad, f"{name} imports {sorted(bad)}"


def test_kernels_and_terrains_import_nothing_from_the_env_or_the_learning_code():
    mods = modules()
    for name, path in mods.items():
        if name.startswith(("slr_warp.kernels", "slr_warp.terrains")):  # the terrain CLI included
            bad = {m for m in imports(name, path, set(mods), module_level_only=False)
                   if not m.startswith(("slr_warp.kernels", "slr_warp.terrains", *BASE))}
            assert not bad, f"{name} imports {sorted(bad)}"


def test_only_the_command_lines_import_the_command_lines():
    # slr_warp.cli is the top: what a command shares with the campaign, the tools or the terrain
    # CLI lives below (slr_warp.checks, slr_warp.signals, runners.config.build_config);
    # ``python -m slr_warp.campaign`` is the campaign command's alias
    mods = modules()
    for name, path in mods.items():
        if not name.startswith("slr_warp.cli") and name != "slr_warp.campaign.__main__":
            bad = {m for m in imports(name, path, set(mods), module_level_only=False) if m.startswith("slr_warp.cli")}
            assert not bad, f"{name} imports {sorted(bad)}"


def test_no_import_cycle_even_through_imports_inside_functions():
    mods = modules()
    graph = {name: imports(name, path, set(mods), module_level_only=False) for name, path in mods.items()}
    graph = {n: {m for m in deps if not n.startswith(m + ".") and m != "slr_warp"} for n, deps in graph.items()}
    state: dict[str, int] = {}

    def visit(n, stack):
        state[n] = 1
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(m):] + [m]))
            if m not in state:
                visit(m, stack + [m])
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n, [n])


def test_no_module_over_500_lines():
    long = {name: n for name, path in modules().items() if (n := len(path.read_text().splitlines())) > 500}
    assert not long, long


def _leaves(cls, prefix=""):
    """(dotted key, field, type) of every field below config dataclass ``cls``, its sections opened."""
    import dataclasses
    import typing

    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            yield from _leaves(hints[f.name], f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", f, hints[f.name]


def test_every_config_field_declares_its_valid_values():
    # a field is added with its range or choices (slr_warp.config_fields), or with a type that
    # lists its values (bool, Literal); the one check, config_problems, reads them
    import typing

    from slr_warp.campaign.plans import Plan
    from slr_warp.config_fields import valid_of
    from slr_warp.runners.config import TrainConfig

    def lists_its_values(hint):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        hint = args[0] if typing.get_origin(hint) in (typing.Union, type(int | None)) and len(args) == 1 else hint
        return hint is bool or typing.get_origin(hint) is typing.Literal

    keys = list(_leaves(TrainConfig)) + list(_leaves(Plan, "plan."))
    undeclared = [key for key, f, hint in keys if valid_of(f) is None and not lists_its_values(hint)]
    assert not undeclared, undeclared
    assert len(keys) > 200  # the whole tree was walked: env, rewards, randomisation, algorithm, runner, plan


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
    """They may read the robot's constants (``slr_warp.robots``), nothing else of the package."""
    mods = modules()
    for name, path in mods.items():
        if name.startswith(("slr_warp.kernels", "slr_warp.terrains")):  # the terrain CLI included
            bad = {m for m in imports(name, path, set(mods), module_level_only=False)
                   if not m.startswith(("slr_warp.kernels", "slr_warp.terrains", "slr_warp.robots", *BASE))}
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


# ----------------------------------------------------------------------------- the env's features


def _owned_arrays(feature, features_ids: set[int]) -> set[int]:
    """Addresses of the Warp arrays ``feature`` holds: its attributes, those of its own helper objects
    (project classes that are not features themselves) and what it names as carried."""
    import warp as wp

    found: set[int] = set()
    seen: set[int] = set()

    def visit(obj, depth):
        if isinstance(obj, wp.array):
            found.add(obj.ptr)
        elif isinstance(obj, (dict, list, tuple)):
            for item in obj.values() if isinstance(obj, dict) else obj:
                visit(item, depth)
        elif depth < 3 and id(obj) not in seen and type(obj).__module__.startswith("slr_warp.") \
                and (depth == 0 or id(obj) not in features_ids) and hasattr(obj, "__dict__"):
            seen.add(id(obj))
            for value in vars(obj).values():
                visit(value, depth + 1)

    visit(feature, 0)
    found.update(a.ptr for a in feature.carried_arrays().values())
    return found


# kernel modules (slr_warp.kernels.<name>) a host module may launch besides its namesake
OTHER_KERNELS = {"terrain": {"curriculum", "terrain_height"}, "command_curriculum": {"commands"}}


def test_each_feature_launches_its_own_kernels_on_its_own_buffers(monkeypatch):
    """Every kernel launch of this project's env code, recorded while an env is built, stepped, reset,
    saved and restored: the feature that launches it (the innermost method of one of ``env.features``
    on the call stack) writes only arrays that feature holds, or the physics' (not a feature's); a
    launch from the env itself writes no feature's array; and a host class in ``envs/X.py`` launches
    the kernels of ``kernels/X.py``."""
    import dataclasses
    import sys

    import torch
    import warp as wp

    from slr_warp.envs.factory import make_env
    from slr_warp.runners.config import train_config

    launches = []
    real_launch = wp.launch

    def recording_launch(kernel, dim, inputs=(), outputs=(), *args, **kwargs):
        frame, callers = sys._getframe(1), []
        while frame is not None:
            owner = frame.f_locals.get("self")
            if owner is not None:
                callers.append(owner)
            frame = frame.f_back
        launches.append((kernel, [a for a in outputs if isinstance(a, wp.array)], callers))
        return real_launch(kernel, dim, inputs, outputs, *args, **kwargs)

    monkeypatch.setattr(wp, "launch", recording_launch)
    cfg = train_config("slr", num_envs=2, seed=1, terrain="rough")  # randomisation on, terrain curriculum
    cfg.env = dataclasses.replace(cfg.env, use_cuda_graph=False, height_scan=True, episode_length_s=0.1)
    env = make_env(cfg, "cpu")
    for _ in range(3):
        env.step(torch.zeros(2, 12))
    env.set_commands(torch.ones(2, 3))
    env.reset(torch.tensor([True, False]))
    env.spread_episode_steps()
    env.randomize_model()
    env.load_state_dict(env.state_dict())

    features = {id(f): f for f in env.features}
    owned = {id(f): _owned_arrays(f, set(features)) for f in env.features}
    by_any = set().union(*owned.values())
    problems = set()
    for kernel, outputs, callers in launches:
        feature = next((c for c in callers if id(c) in features), None)
        host = next((c for c in callers if type(c).__module__.startswith("slr_warp.envs.")), None)
        name = getattr(kernel, "key", str(kernel))
        module = getattr(getattr(kernel, "module", None), "name", "")
        ours = module.startswith("slr_warp.kernels.")
        for out in outputs:  # the solver's own launches (building it, stepping) may write the model's arrays
            if out.ptr in by_any and (out.ptr not in owned[id(feature)] if feature is not None else ours):
                writer = type(feature or host).__name__
                holders = [type(f).__name__ for i, f in features.items() if out.ptr in owned[i]]
                problems.add(f"{writer} launches {name} on an array of {holders}")
        if ours and host is not None:
            here = type(host).__module__.rpartition(".")[2]
            if module.rpartition(".")[2] not in {here} | OTHER_KERNELS.get(here, set()):
                problems.add(f"{type(host).__name__} (envs/{here}.py) launches {name} of {module}")
    assert not problems, "\n".join(sorted(problems))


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


"""slr-warp: SLR quadruped locomotion on NVIDIA Newton and Warp."""

import importlib.util as _util
import sys as _sys
from pathlib import Path as _Path

__version__ = "0.1.0"


def _mount_root_folders() -> None:
    """Make the project-root folders ``kernels/`` and ``terrains/`` the subpackages
    ``slr_warp.kernels`` / ``slr_warp.terrains`` when running from a checkout.

    ``pyproject.toml`` maps them the same way for installs; this also covers a checkout that is
    only on ``PYTHONPATH``. In an installed wheel the folders live inside the package and nothing
    happens here.
    """
    package_dir = _Path(__file__).resolve().parent
    for name in ("kernels", "terrains"):
        full = f"{__name__}.{name}"
        folder = package_dir.parent / name
        if full in _sys.modules or (package_dir / name).exists() or not (folder / "__init__.py").is_file():
            continue
        spec = _util.spec_from_file_location(full, folder / "__init__.py", submodule_search_locations=[str(folder)])
        module = _util.module_from_spec(spec)
        _sys.modules[full] = module
        spec.loader.exec_module(module)
        globals()[name] = module


_mount_root_folders()

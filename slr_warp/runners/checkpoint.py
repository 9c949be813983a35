"""Checkpoints: written atomically (:mod:`slr_warp.outputs`), read with ``weights_only=True``."""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path
from typing import Any

import torch

from slr_warp.outputs import replace_atomically, write_text_atomic  # noqa: F401 - also ckpt.write_text_atomic
from slr_warp.runners.config import config_differences, to_dict, train_config


_CHECKPOINT_NAME = re.compile(r"model_(\d+)\.pt")


def checkpoints_by_iteration(folder: Path) -> dict[int, Path]:
    """``{iteration: path}`` of the ``model_N.pt`` files in ``folder``, in iteration order (empty
    if none or no such folder)."""
    found = {}
    if Path(folder).is_dir():
        for path in Path(folder).iterdir():
            match = _CHECKPOINT_NAME.fullmatch(path.name)
            if match and path.is_file():
                found[int(match.group(1))] = path
    return dict(sorted(found.items()))


class CheckpointError(ValueError):
    """A checkpoint cannot be used for this run."""


def write_atomic(path: Path, payload: dict[str, Any]) -> None:
    """``torch.save`` ``payload`` to ``path`` atomically."""
    replace_atomically(path, lambda tmp: torch.save(payload, tmp))


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Delete the temporary files a process killed during :func:`replace_atomically` left in
    ``folder`` (``<name>.<random>.tmp``); returns them."""
    stale = [p for p in Path(folder).glob("*.*.tmp") if p.is_file()] if Path(folder).is_dir() else []
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


def read(path: Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a checkpoint written by :func:`write_atomic` (tensors and plain containers only).

    Raises :class:`CheckpointError` (one line) for a missing, foreign or damaged file (every record
    against its CRC-32) and for non-finite weights or optimiser state."""
    path = Path(path)
    if path.is_dir():
        found = sorted(path.glob("model_*.pt"), key=lambda p: p.stat().st_mtime)
        hint = f", e.g. {found[-1]}" if found else " (this one holds none)"
        raise CheckpointError(f"'{path}' is a folder: pass one of its model_N.pt checkpoints{hint}")
    if not path.is_file():
        raise CheckpointError(f"checkpoint '{path}' does not exist")
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"'{path}' is not a torch checkpoint file (torch.save writes a zip archive)")
    with zipfile.ZipFile(path) as archive:
        if any(name.split("/", 1)[-1].startswith("code/") for name in archive.namelist()):
            raise CheckpointError(f"'{path}' is an exported TorchScript policy, not a training checkpoint: "
                                  "pass the run's model_N.pt")
        try:
            damaged = archive.testzip()  # every record against the CRC-32 torch.save stored with it
        except (zipfile.BadZipFile, OSError, EOFError) as exc:
            damaged = f"the archive ({exc})"
    if damaged:  # a record is named inside the archive's folder, which torch.save named after the temporary file
        record = damaged.split("/", 1)[-1]
        raise CheckpointError(f"'{path}' is damaged: its record {record} does not match its stored checksum (a "
                              "corrupt or partly copied file); use another checkpoint of the run")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # corrupt file, foreign pickle, ...
        raise CheckpointError(f"'{path}' is not a readable slr-warp checkpoint: {exc}") from exc
    if not isinstance(state, dict):
        raise CheckpointError(f"'{path}' holds a {type(state).__name__}, not an slr-warp checkpoint (a dict)")
    from slr_warp.runners.non_finite import non_finite_entries

    bad = non_finite_entries(state.get("algorithm", {}))
    if bad:  # a NaN weight would evaluate, export or resume into NaN
        more = f" and {len(bad) - 3} more" if len(bad) > 3 else ""
        raise CheckpointError(f"'{path}' holds non-finite (NaN or infinite) weights in {', '.join(bad[:3])}{more}: it "
                              "cannot be evaluated, exported or resumed; use an earlier checkpoint of the run")
    return state


# Keys that may differ between a checkpoint's run and the run that resumes it.
RESUMABLE_CHANGES = ("runner.max_iterations", "runner.save_interval", "runner.capture_policy", "runner.capture_update",
                     "runner.random_episode_start", "runner.init_weights", "runner.critic_warmup_iterations",
                     "env.cuda_stream")


# What the weights of a policy were trained to read and write: a start from weights only (an imported
# policy) must keep these; the rest of the run's configuration is the new run's own.
WEIGHT_KEYS = ("algorithm.method", "algorithm.network.", "env.observations.history_length",
               "env.observations.ang_vel_scale", "env.observations.lin_vel_cmd_scale",
               "env.observations.yaw_cmd_scale", "env.observations.joint_pos_scale",
               "env.observations.joint_vel_scale", "env.observations.clip", "env.action_scale",
               "env.hip_action_scale", "env.action_filter", "env.action_clip")


def starts_from_weights(checkpoint: dict[str, Any]) -> bool:
    """True for a checkpoint that holds a policy at iteration 0 and no run state to continue (no
    env state): an imported policy. Training from it starts a new run at its weights."""
    return "env" not in checkpoint and checkpoint.get("iteration") == 0


def run_differences(saved: dict, other: dict, algo: str) -> list[str]:
    """The keys (``"key: a != b"``) in which two runs' configs (dicts, ``saved`` the older) differ
    beyond :data:`RESUMABLE_CHANGES`; a key missing from ``saved`` counts as method ``algo``'s default."""
    defaults = to_dict(train_config(algo))
    return [d for d in config_differences(saved, other, defaults=defaults) if not d.startswith(RESUMABLE_CHANGES)]


def check_compatible(checkpoint: dict[str, Any], cfg) -> None:
    """Raise CheckpointError unless ``checkpoint`` was written by a run with the same config (for a
    start from weights: the same :data:`WEIGHT_KEYS`)."""
    if "config" not in checkpoint:
        raise CheckpointError("checkpoint has no saved config: it was not written by slr-warp's trainer")
    try:
        saved = json.loads(checkpoint["config"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"the checkpoint's saved config is not valid JSON ({exc})") from exc
    diffs = run_differences(saved, to_dict(cfg), cfg.algo)
    if starts_from_weights(checkpoint):
        # the std comes with the weights
        diffs = [d for d in diffs if d.startswith(WEIGHT_KEYS) and not d.startswith("algorithm.network.init_noise_std")]
        if diffs:
            flags = json.loads(checkpoint.get("imported", "{}")).get("train_flags", "")
            hint = f" (it was imported for: {flags})" if flags else ""
            listed = "\n  ".join(diffs[:20])
            raise CheckpointError(
                "the policy in the checkpoint was trained for other networks, observations or actions (saved != "
                f"requested):\n  {listed}\nTrain on from it with flags that keep these{hint}."
            )
        return
    if diffs:
        listed = "\n  ".join(diffs[:20])
        raise CheckpointError(
            "the checkpoint comes from another configuration (saved != requested):\n  "
            f"{listed}\nResume with the same flags as the original run (see config.json next to it)."
        )

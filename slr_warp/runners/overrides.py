"""``--set KEY=VALUE``: change single fields of a run's config from the command line.

Keys are the dotted paths of ``config.json`` (``env.randomization.friction_range``,
``algorithm.ppo.learning_rate``); a value is read as its field's type: ``true`` / ``false`` for
switches, a number, a name from the field's choices, comma-separated items for a range or list
(``0.2,1.25``), ``none`` for a field that may be empty. Fields that have a flag of their own
(``--num-envs``, ``--seed``, ``--kp``, ...) are refused with the flag's name. Only the types are
read here; the values' ranges are checked with the whole config
(:func:`slr_warp.runners.config.build_config`).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Sequence
from typing import Any

FLAG_KEYS = {
    "algo": "--algo",
    "algorithm.method": "--algo",
    "seed": "--seed",
    "env.seed": "--seed",
    "terrain": "--terrain",
    "env.num_envs": "--num-envs",
    "env.kp": "--kp",
    "env.kd": "--kd",
    "env.non_colliding_geoms": "--non-colliding",
    "runner.max_iterations": "--max-iterations",
    "runner.save_interval": "--save-interval",
    "runner.capture_policy": "--capture-policy",
    "runner.capture_update": "--capture-update",
}
"""Keys set by flags of their own (or derived from them) -> the flag: ``--set`` would fight the
flag, and messages about these keys name the flag."""
ALSO_SET_BY = {"env.kp": "--control", "env.kd": "--control"}
"""Keys that a preset flag sets too."""

TRUE, FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


class OverrideError(ValueError):
    """A ``--set`` item that names no field or holds a value its field cannot take."""


def leaf_keys(cfg: Any, prefix: str = "") -> list[str]:
    """Every settable dotted key below config dataclass ``cfg``."""
    keys = []
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            keys += leaf_keys(value, f"{prefix}{f.name}.")
        else:
            keys.append(f"{prefix}{f.name}")
    return keys


def _scalar(text: str, hint: Any, key: str) -> Any:
    """``text`` read as one value of type ``hint`` (bool, int, float, str or a Literal)."""
    word = text.strip()
    if typing.get_origin(hint) is typing.Literal:
        choices = typing.get_args(hint)
        if word not in choices:
            raise OverrideError(f"--set {key}: '{word}' is not one of {', '.join(map(str, choices))}")
        return word
    if hint is bool:
        if word.lower() in TRUE:
            return True
        if word.lower() in FALSE:
            return False
        raise OverrideError(f"--set {key}: '{word}' is not a switch value (true or false)")
    if hint is int:
        try:
            return int(word)
        except ValueError:
            raise OverrideError(f"--set {key}: '{word}' is not a whole number") from None
    if hint is float:
        try:
            value = float(word)
        except ValueError:
            raise OverrideError(f"--set {key}: '{word}' is not a number") from None
        if not math.isfinite(value):
            raise OverrideError(f"--set {key}: the value must be finite, got {word}")
        return value
    if hint is str:
        if not word:
            raise OverrideError(f"--set {key}: the value is empty")
        return word
    raise OverrideError(f"--set {key}: fields of type {hint} cannot be set from the command line")


def parse_value(text: str, hint: Any, key: str) -> Any:
    """``text`` read as a value of the field type ``hint``; ``key`` names the field in errors."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        optional = type(None) in args
        rest = [a for a in args if a is not type(None)]
        if optional and text.strip().lower() in ("none", "null"):
            return None
        if len(rest) == 1:
            return parse_value(text, rest[0], key)
        raise OverrideError(f"--set {key}: fields of type {hint} cannot be set from the command line")
    if origin is tuple:
        items = text.split(",") if text.strip() else []
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_scalar(t, args[0], key) for t in items)
        if len(items) != len(args):
            raise OverrideError(f"--set {key}: needs {len(args)} comma-separated values (e.g. "
                                f"{','.join(['1'] * len(args))}), got {len(items)} in '{text}'")
        return tuple(_scalar(t, a, key) for t, a in zip(items, args))
    return _scalar(text, hint, key)


def _unknown(key: str, cfg: Any) -> OverrideError:
    keys = leaf_keys(cfg)
    close = difflib.get_close_matches(key, keys, n=3, cutoff=0.6)
    if not close:  # a mistyped section still has the right last word
        close = [k for k in keys if k.rsplit(".", 1)[-1] == key.rsplit(".", 1)[-1]][:3]
    hint = f"; did you mean {' or '.join(close)}?" if close else "; the keys are those of the run's config.json"
    return OverrideError(f"--set {key}: no such config key{hint}")


def apply_overrides(cfg: Any, items: Sequence[str]) -> dict[str, Any]:
    """Set each ``KEY=VALUE`` of ``items`` on config dataclass ``cfg`` in place.

    Returns ``{key: value}`` as set. Raises OverrideError naming the item on a missing ``=``, a
    key that is no field (with the nearest keys), a section instead of a field, a key owned by a
    flag, a key given twice, or a value its field's type cannot take (a range is not checked here).
    """
    done: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise OverrideError(f"--set '{item}': write KEY=VALUE, e.g. env.randomization.restitution=false")
        if key in FLAG_KEYS:
            also = f" (or {ALSO_SET_BY[key]})" if key in ALSO_SET_BY else ""
            raise OverrideError(f"--set {key}: use {FLAG_KEYS[key]}{also} for this key")
        if key in done:
            raise OverrideError(f"--set {key}: given twice")
        section, current = None, cfg
        for name in key.split("."):
            if not dataclasses.is_dataclass(current) or name not in {f.name for f in dataclasses.fields(current)}:
                raise _unknown(key, cfg)
            section, current = current, getattr(current, name)
        if dataclasses.is_dataclass(current):
            example = leaf_keys(current, f"{key}.")[0]
            raise OverrideError(f"--set {key}: is a section, not a value; set one of its keys, e.g. {example}")
        value = parse_value(text, typing.get_type_hints(type(section))[name], key)
        setattr(section, name, value)  # its range is checked with the whole config (build_config)
        done[key] = value
    return done

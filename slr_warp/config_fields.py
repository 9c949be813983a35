"""What each config field may hold, declared beside the field, and the one check of a config.

A field states its valid values with its default::

    gamma: float = ranged(0.99, "(0, 1]", "the discount")
    actor_hidden_dims: tuple[int, ...] = ranged((512, 256, 128), ">= 1")   # every item
    friction_range: tuple[float, float] = ranged((0.2, 2.75), ">= 0", ordered=True)
    targets: tuple[str, ...] = one_of(("privileged",), ESTIMATION_TARGETS, nonempty=True)
    experiment: str = text("go2_slr")
    terrain: str = checked("rough", terrain_problem)

A ``bool`` or ``Literal[...]`` field needs nothing more: its type lists its values. Relations
between fields are a section's ``relation_problems(prefix)`` method (run once its fields are
valid). :func:`config_problems` checks a whole nested config against all of it; a field that
declares nothing is a programming error (``TypeError``), so that no field is added without its
range. Imports nothing of the project.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["FLOAT32_MAX", "Valid", "checked", "config_problems", "one_of", "ranged", "text", "valid_of"]

FLOAT32_MAX = 3.4028234663852886e38
"""The largest finite float32: the kernels' and networks' precision."""


@dataclass(frozen=True)
class Valid:
    """The valid values of one field.

    ``interval`` bounds every number (a number, or each item of a tuple): ``"any"`` (finite),
    ``"> 0"``, ``">= 1"``, ``"< 1"``, ``"<= 1"`` or ``"(0, 1]"`` (brackets include, parentheses
    exclude; bounds are numbers or ``pi``). ``choices`` lists the values of a text (or of each
    item). ``ordered``: a (min, max) pair with min <= max. ``nonempty``: a tuple that holds at
    least one item. ``check``: value -> why it is invalid, or None. ``why`` names the field in
    messages ("the discount").
    """

    interval: str | None = None
    choices: tuple | None = None
    ordered: bool = False
    nonempty: bool = False
    check: Callable[[Any], str | None] | None = None
    why: str = ""

    def __post_init__(self) -> None:
        if self.interval is not None:
            _bounds(self.interval)  # a typo in a declaration fails on import


def _field(default: Any, valid: Valid, factory: Callable[[], Any] | None = None) -> Any:
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata={"valid": valid})
    return dataclasses.field(default=default, metadata={"valid": valid})


def ranged(default: Any, interval: str, why: str = "", *, ordered: bool = False, nonempty: bool = False) -> Any:
    """A number field (or a tuple of numbers) whose values lie in ``interval`` (see :class:`Valid`)."""
    return _field(default, Valid(interval=interval, ordered=ordered, nonempty=nonempty, why=why))


def one_of(default: Any, choices, why: str = "", *, nonempty: bool = False) -> Any:
    """A text field (or a tuple of texts) holding one of ``choices`` (each item of a tuple)."""
    return _field(default, Valid(choices=tuple(choices), nonempty=nonempty, why=why))


def text(default: Any = dataclasses.MISSING, why: str = "") -> Any:
    """A text field that may hold any non-empty text (no default: a field that must be given)."""
    return _field(default, Valid(why=why))


def checked(default: Any, check: Callable[[Any], str | None], why: str = "", *,
            factory: Callable[[], Any] | None = None) -> Any:
    """A field whose value ``check(value)`` judges (None: valid, else why not); a mutable default
    comes from ``factory``."""
    return _field(default, Valid(check=check, why=why), factory)


def valid_of(f: dataclasses.Field) -> Valid | None:
    """The declaration of dataclass field ``f``, or None."""
    return f.metadata.get("valid")


def _number(word: str) -> float:
    word = word.strip()
    body = word.lstrip("+-")
    value = {"pi": math.pi, "inf": math.inf}[body] if body in ("pi", "inf") else float(body)
    return -value if word.startswith("-") else value


def _bounds(interval: str) -> tuple[float, bool, float, bool]:
    """``interval`` -> (low, low included, high, high included)."""
    s = interval.strip()
    if s == "any":
        return -math.inf, False, math.inf, False
    for op, closed in ((">=", True), ("<=", True), (">", False), ("<", False)):
        if s.startswith(op):
            value = _number(s[len(op):])
            return (value, closed, math.inf, False) if op[0] == ">" else (-math.inf, False, value, closed)
    if s[0] in "([" and s[-1] in ")]" and s.count(",") == 1:
        low, high = s[1:-1].split(",")
        return _number(low), s[0] == "[", _number(high), s[-1] == "]"
    raise ValueError(f"unreadable interval {interval!r}")


def _inside(value: float, interval: str) -> bool:
    low, low_in, high, high_in = _bounds(interval)
    return (low < value or (low_in and value == low)) and (value < high or (high_in and value == high))


def _wording(interval: str) -> str:
    return "finite" if interval == "any" else interval if interval[0] in "<>" else f"in {interval}"


def _type_name(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}s"
        return f"{len(args)} values ({', '.join(_type_name(a) for a in args)})"
    if origin is dict:
        return f"a table of {_type_name(args[0])} -> {_type_name(args[1])}"
    if origin in (typing.Union, types.UnionType):
        return " or ".join("none" if a is type(None) else _type_name(a) for a in args)
    return {bool: "true or false", int: "a whole number", float: "a number", str: "a text"}.get(hint, str(hint))


def _typed(value: Any, hint: Any) -> bool:
    """Whether ``value`` has the field type ``hint`` (an int passes for a float)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_typed(value, a) for a in args)
    if hint is type(None):
        return value is None
    if origin is typing.Literal:
        return value in args
    if origin is tuple:
        if not isinstance(value, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_typed(v, args[0]) for v in value)
        return len(value) == len(args) and all(_typed(v, a) for v, a in zip(value, args))
    if origin is dict:
        return isinstance(value, dict) and all(_typed(k, args[0]) and _typed(v, args[1]) for k, v in value.items())
    if hint is Any:
        return True
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, hint)


def _declared(hint: Any) -> bool:
    """A type that lists its own values: bool, a Literal, or either of them optional."""
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and len(args) == 1:
        hint = args[0]
    return hint is bool or typing.get_origin(hint) is typing.Literal


def field_problems(name: str, value: Any, hint: Any, valid: Valid | None) -> list[str]:
    """Why ``value`` is no valid value of a field of type ``hint`` declared ``valid``
    (messages name the field ``name``)."""
    if valid is None and not _declared(hint):
        raise TypeError(f"config field {name} declares no valid values (see slr_warp.config_fields)")
    if not _typed(value, hint):
        if typing.get_origin(hint) is typing.Literal:
            return [f"{name} must be one of {', '.join(map(str, typing.get_args(hint)))}, got {value!r}"]
        return [f"{name} must be {_type_name(hint)}, got {value!r}"]
    if value is None or valid is None:
        return []
    label = f"{name} ({valid.why})" if valid.why else name
    items = value if isinstance(value, tuple) else (value,)
    floats = [v for v in items if isinstance(v, float)]
    if any(not math.isfinite(v) or abs(v) > FLOAT32_MAX for v in floats):
        return [f"{name} = {value!r} is not a finite float32 (|x| <= 3.4e38): it would overflow to inf or NaN "
                "in the simulation or the networks"]
    if isinstance(value, tuple) and valid.nonempty and not value:
        return [f"{label} needs at least one value"]
    if isinstance(value, str) and not value.strip():
        return [f"{label} must not be empty"]
    if valid.interval is not None:
        bad = [v for v in items if not _inside(v, valid.interval)]
        if bad:
            each = "every value must be" if isinstance(value, tuple) else "must be"
            return [f"{label} {each} {_wording(valid.interval)}, got {value!r}"]
    if valid.choices is not None:
        bad = [v for v in items if v not in valid.choices]
        if bad:
            what = f"one of {', '.join(map(str, valid.choices))}"
            return [f"{label} must be {what if not isinstance(value, tuple) else 'made of ' + what}, got {value!r}"]
    if valid.ordered and len(value) == 2 and value[0] > value[1]:
        return [f"{label} range {value} has min > max"]
    if valid.check is not None:
        problem = valid.check(value)
        if problem:
            return [f"{label}: {problem}"]
    return []


def config_problems(cfg: Any, prefix: str = "", names: Mapping[str, str] | None = None) -> list[str]:
    """Every reason why config dataclass ``cfg`` (nested sections included) cannot run: values
    of the wrong type, outside their declared range or choices, then the sections' relations.
    Keys are dotted from ``prefix``; ``names`` shows some keys otherwise (a flag: ``--num-envs``)."""
    names = names or {}
    hints = typing.get_type_hints(type(cfg))
    problems = []
    for f in dataclasses.fields(cfg):
        key, value, hint = f"{prefix}{f.name}", getattr(cfg, f.name), hints[f.name]
        if dataclasses.is_dataclass(hint):
            if dataclasses.is_dataclass(value) and isinstance(value, hint):
                problems += config_problems(value, key + ".", names)
            else:
                problems.append(f"{names.get(key, key)} must be a section of keys, got {value!r}")
            continue
        problems += field_problems(names.get(key, key), value, hint, valid_of(f))
    relations = getattr(cfg, "relation_problems", None)
    if not problems and relations is not None:
        problems += relations(prefix)
    return problems

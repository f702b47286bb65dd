"""Turning plain data (from YAML) into typed recipe dataclasses, strictly.

Every value is checked against the field's type hint and constraints; unknown keys are errors.
Supported hints: ``bool``, ``int`` (a whole float is accepted: ``1e5`` is 100000; ``100.5`` and
``True`` are not), ``float`` (an int is accepted), ``str``, ``Any``, ``Literal[...]``,
``X | None``, ``list[X]``, ``tuple[X, ...]``, ``dict[str, X]`` and nested dataclasses.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, Literal, TypeVar, Union

from marl_gn.config.errors import RecipeError
from marl_gn.config.fields import describe_constraints

T = TypeVar("T")
SourceOf = Callable[[str], "str | None"]


class _Mismatch(Exception):
    """Raised inside the converter; turned into a RecipeError with the key's source."""

    def __init__(self, message: str, key: str):
        self.message = message
        self.key = key


def describe_type(tp: Any) -> str:
    """A type hint in words, as used in error messages and generated docs.

    Example:
        >>> describe_type(list[int])
        'list of int'
        >>> describe_type(int | None)
        'int or null'
    """
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return "any value"
    if tp is type(None):
        return "null"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (Union, types.UnionType):
        return " or ".join(describe_type(a) for a in args)
    if origin in (list, tuple):
        return f"list of {describe_type(args[0])}" if args else "list"
    if origin is dict:
        return f"mapping of str to {describe_type(args[1])}" if args else "mapping"
    if dataclasses.is_dataclass(tp):
        return "mapping"
    return getattr(tp, "__name__", str(tp))


def _show(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})"


def _convert(tp: Any, value: Any, key: str, source_of: SourceOf) -> Any:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise _Mismatch(f"expected a mapping of settings, got {_show(value)}", key)
        return _build(tp, value, key, source_of)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in (a for a in args if a is not type(None)):
            try:
                return _convert(arg, value, key, source_of)
            except _Mismatch as err:
                errors.append(err)
        if len(errors) == 1:
            raise errors[0]
        raise _Mismatch(f"expected {describe_type(tp)}, got {_show(value)}", key)
    if origin is Literal:
        if value not in args or isinstance(value, bool) != any(isinstance(a, bool) for a in args):
            allowed = ", ".join(map(str, args))
            raise _Mismatch(f"invalid value {value!r} (allowed: {allowed})", key)
        return value
    if origin in (list, tuple):
        if not isinstance(value, list | tuple):
            raise _Mismatch(f"expected {describe_type(tp)}, got {_show(value)}", key)
        items = [_convert(args[0], v, f"{key}.{i}", source_of) for i, v in enumerate(value)]
        return items if origin is list else tuple(items)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise _Mismatch(f"expected {describe_type(tp)}, got {_show(value)}", key)
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise _Mismatch(f"keys must be strings, got {_show(k)}", key)
            out[k] = _convert(args[1], v, f"{key}.{k}", source_of)
        return out
    if tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            if not math.isfinite(value):
                raise _Mismatch(f"expected a finite number, got {value!r}", key)
            return float(value)
    elif tp is int and isinstance(value, float):
        return _whole(value, key)
    elif tp in (int, str, bool):
        if isinstance(value, tp) and not (tp is int and isinstance(value, bool)):
            return value
    else:  # pragma: no cover - a schema bug, not a user error
        raise TypeError(f"unsupported type hint {tp!r} for {key}")
    raise _Mismatch(f"expected {describe_type(tp)}, got {_show(value)}", key)


EXACT_INTS = 2**53
"""Floats up to this size hold every integer exactly; a larger one may not be the one written."""


def _whole(value: float, key: str) -> int:
    """A float that is a whole number as an int (YAML reads ``1e5`` and ``100000.0`` as
    floats); any other float is refused with the nearest ints to write."""
    if not math.isfinite(value):
        raise _Mismatch(f"expected int, got {_show(value)}", key)
    if not value.is_integer():
        low = math.floor(value)
        raise _Mismatch(f"expected int, got {_show(value)}; write {low} or {low + 1}", key)
    if abs(value) > EXACT_INTS:
        raise _Mismatch(
            f"expected int, got {_show(value)}; a float above 2**53 may not be the number "
            "written: write its digits",
            key,
        )
    return int(value)


def _check_constraints(f: dataclasses.Field, value: Any, key: str) -> None:
    if value is None:
        return
    meta = f.metadata
    tests = {
        "ge": lambda b: value >= b,
        "gt": lambda b: value > b,
        "le": lambda b: value <= b,
        "lt": lambda b: value < b,
    }
    for name, ok in tests.items():
        if name in meta and not ok(meta[name]):
            raise _Mismatch(f"invalid value {value!r} (allowed: {describe_constraints(f)})", key)
    if "choices" in meta and value not in meta["choices"]:
        allowed = ", ".join(map(str, meta["choices"])) or "none registered"
        raise _Mismatch(f"invalid value {value!r} (allowed: {allowed})", key)
    if "check" in meta and (problem := meta["check"](value)):
        raise _Mismatch(problem, key)


def _build(cls: type[T], data: Mapping[str, Any], prefix: str, source_of: SourceOf) -> T:
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = typing.get_type_hints(cls)
    for name in data:
        if name not in fields:
            key = f"{prefix}.{name}" if prefix else str(name)
            close = difflib.get_close_matches(str(name), fields, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise _Mismatch(f"unknown key (allowed: {', '.join(fields)}){hint}", key)
    kwargs = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        kwargs[name] = _convert(hints[name], value, key, source_of)
        _check_constraints(fields[name], kwargs[name], key)
    return cls(**kwargs)


def from_dict(cls: type[T], data: Mapping[str, Any], source_of: SourceOf | None = None) -> T:
    """Build dataclass ``cls`` from ``data``, checking every key, type and constraint.

    Args:
        cls (type): the dataclass (its fields may be nested dataclasses).
        data (mapping): plain data, e.g. parsed YAML. Missing keys take the field defaults.
        source_of (callable, optional): maps a dotted key to the file or override that set it,
            for error messages.

    Raises:
        RecipeError: naming the key, its source and what is allowed.

    Example:
        >>> from dataclasses import dataclass
        >>> @dataclass
        ... class Opt:
        ...     lr: float = 1e-3
        ...     steps: int = 10
        >>> from_dict(Opt, {"lr": 1, "steps": 1e5})
        Opt(lr=1.0, steps=100000)
        >>> from_dict(Opt, {"lr": "big"}, lambda key: "r.yaml")
        Traceback (most recent call last):
        ...
        marl_gn.config.errors.RecipeError: r.yaml: lr: expected float, got 'big' (str)
        >>> from_dict(Opt, {"steps": 100.5}, lambda key: "r.yaml")
        Traceback (most recent call last):
        ...
        marl_gn.config.errors.RecipeError: r.yaml: steps: expected int, got 100.5 (float); write \
100 or 101
    """
    source_of = source_of or (lambda key: None)
    try:
        return _build(cls, data, "", source_of)
    except _Mismatch as err:
        raise RecipeError(err.message, source=source_of(err.key), key=err.key) from None

"""Declaring recipe settings: :func:`setting` and the field docstrings read by :func:`field_docs`.

A setting is a dataclass field whose docstring is the string literal right below it (the
attribute-docstring convention of Sphinx). Constraints that a type cannot say (ranges, names from a
registry, a custom check) go in the field's metadata through :func:`setting`.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
import textwrap
from collections.abc import Callable, Collection
from functools import cache
from typing import Any

_NO_DEFAULT: Any = dataclasses.MISSING


def setting(
    default: Any = _NO_DEFAULT,
    *,
    default_factory: Callable[[], Any] = _NO_DEFAULT,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    choices: Collection[str] | None = None,
    check: Callable[[Any], str | None] | None = None,
) -> Any:
    """A dataclass field with validation metadata.

    Args:
        default (Any): the default value.
        default_factory (callable): builds the default value (for lists and dicts).
        ge, gt, le, lt (float, optional): bounds on a number (``>=``, ``>``, ``<=``, ``<``).
        choices (collection of str, optional): allowed names, typically a
            :class:`~marl_gn.config.registry.Registry`; read when the recipe is loaded, so a
            registry filled later is honoured.
        check (callable, optional): returns an error text for a bad value, ``None`` if fine.

    Example:
        >>> from dataclasses import dataclass, fields
        >>> @dataclass
        ... class Opt:
        ...     lr: float = setting(1e-3, gt=0)
        ...     "Learning rate."
        >>> fields(Opt)[0].metadata["gt"]
        0
    """
    metadata = {
        k: v
        for k, v in dict(ge=ge, gt=gt, le=le, lt=lt, choices=choices, check=check).items()
        if v is not None
    }
    return dataclasses.field(default=default, default_factory=default_factory, metadata=metadata)


@cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstring of each field of dataclass ``cls``, read from its source.

    Example:
        >>> from marl_gn.config import EnvConfig
        >>> field_docs(EnvConfig)["max_steps"]
        'Episode length in steps (MPE default 25).'

    """
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__[:-1]):
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        body = ast.parse(source).body[0].body  # type: ignore[attr-defined]
        for node, after in itertools.pairwise(body):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)
            ):
                docs[node.target.id] = inspect.cleandoc(after.value.value)
    return docs


def describe_constraints(f: dataclasses.Field) -> str:
    """The metadata constraints of a field in words, e.g. ``">= 1"`` (for errors and docs)."""
    symbols = {"ge": ">=", "gt": ">", "le": "<=", "lt": "<"}
    parts = [f"{symbols[k]} {f.metadata[k]}" for k in symbols if k in f.metadata]
    if "choices" in f.metadata:
        parts.append("one of " + ", ".join(map(str, f.metadata["choices"])))
    return ", ".join(parts)

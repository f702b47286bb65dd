"""Explicit name -> object registries.

Recipes pick classes by a short name from a registry that the code fills in; they never name a
dotted import path. The schema checks a name against its registry when a recipe is loaded, so a
typo stops the program before any work.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Generic, TypeVar

T = TypeVar("T")


class Registry(Mapping[str, T], Generic[T]):
    """A read-only mapping from names to objects, filled with :meth:`register`.

    Args:
        kind (str): what the registry holds, used in error messages (``"model"``).

    Example:
        >>> models = Registry("model")
        >>> @models.register("double")
        ... def double(x):
        ...     return 2 * x
        >>> models["double"](3)
        6
        >>> models.get_or_raise("triple")
        Traceback (most recent call last):
        ...
        KeyError: "unknown model 'triple' (allowed: double)"
    """

    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, T] = {}

    def register(self, name: str, obj: T | None = None) -> Callable[[T], T] | T:
        """Register ``obj`` under ``name``; used as a decorator when ``obj`` is omitted."""

        def add(item: T) -> T:
            if name in self._items:
                raise KeyError(f"{self.kind} {name!r} is already registered")
            self._items[name] = item
            return item

        return add if obj is None else add(obj)

    def get_or_raise(self, name: str) -> T:
        """Return the object named ``name`` or raise a ``KeyError`` listing the allowed names."""
        if name not in self._items:
            raise KeyError(f"unknown {self.kind} {name!r} (allowed: {', '.join(self)})")
        return self._items[name]

    def __getitem__(self, name: str) -> T:
        return self._items[name]

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self._items))

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"Registry(kind={self.kind!r}, names={list(self)})"

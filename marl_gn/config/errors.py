"""The one error type of the recipe layer."""

from __future__ import annotations

from marl_gn.errors import MarlGnError


class RecipeError(MarlGnError, ValueError):
    """A recipe (YAML file or command-line override) is invalid.

    The message is a single line naming where the problem is (``source``), which setting
    (``key``) and what is allowed, so the command line can print it as is.

    Args:
        message (str): what is wrong and what is allowed.
        source (str, optional): the file or the override that holds the bad value.
        key (str, optional): the dotted name of the setting.

    Example:
        >>> str(RecipeError("expected int, got 'x'", source="r.yaml", key="env.num_agents"))
        "r.yaml: env.num_agents: expected int, got 'x'"
    """

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None):
        self.message = message
        self.source = source
        self.key = key
        super().__init__(str(self))

    def __str__(self) -> str:
        parts = [p for p in (self.source, self.key) if p]
        return ": ".join([*parts, self.message])

"""Reading YAML: every file marl_gn reads (recipes and the files they extend, a run's
``recipe.yaml``, a sweep's ``sweep.yaml`` and ``job.yaml``, a stage's ``stage.yaml``) and every
override value is parsed by :func:`parse_yaml`.

PyYAML keeps the last of a key given twice in one mapping, so that a recipe with two ``control:``
blocks silently loses the first; here a key given twice, at any depth, is an error naming the key
and both lines.

Example:
    >>> parse_yaml("env:\\n  num_agents: 3\\n  num_agents: 4\\n")
    Traceback (most recent call last):
    ...
    marl_gn.config.yaml_files.DuplicateKeyError: duplicate key 'env.num_agents' (lines 2 and 3)
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from marl_gn.errors import FileFormatError

_MERGE = "tag:yaml.org,2002:merge"


class DuplicateKeyError(yaml.MarkedYAMLError):
    """A mapping of a YAML document holds a key twice.

    Args:
        key (str): The dotted name of the key (``control.eval.episodes``; a list item by its
            index, ``tags.0``).
        first (yaml.Mark): Where the key is first written.
        again (yaml.Mark): Where it is written again.
    """

    def __init__(self, key: str, first: yaml.Mark, again: yaml.Mark):
        super().__init__("first given here", first, f"duplicate key {key!r}", again)
        self.key = key
        self.lines = (first.line + 1, again.line + 1)

    def __str__(self) -> str:
        first, again = self.lines
        where = f"lines {first} and {again}" if first != again else f"twice on line {first}"
        return f"duplicate key {self.key!r} ({where})"


class UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader that refuses a key given twice in one mapping, at any depth.

    The keys a merge (``<<: *base``) brings in may be set again: that is what a merge is for.
    """

    def construct_document(self, node: yaml.Node) -> Any:
        _check_unique_keys(self, node)
        return super().construct_document(node)


def _check_unique_keys(loader: yaml.SafeLoader, root: yaml.Node) -> None:
    """Raise :class:`DuplicateKeyError` for the first mapping (in document order) that holds a
    key twice. Each node is visited once, so that aliases of aliases cost nothing more."""
    stack: list[tuple[yaml.Node, str]] = [(root, "")]
    visited: set[int] = set()
    while stack:
        node, path = stack.pop()
        if id(node) in visited:
            continue
        visited.add(id(node))
        children: list[tuple[yaml.Node, str]] = []
        if isinstance(node, yaml.SequenceNode):
            children = [(item, f"{path}{i}.") for i, item in enumerate(node.value)]
        elif isinstance(node, yaml.MappingNode):
            first: dict[Any, yaml.Node] = {}
            for key_node, value_node in node.value:
                if key_node.tag == _MERGE or not isinstance(key_node, yaml.ScalarNode):
                    children.append((value_node, path))
                    continue
                key = loader.construct_object(key_node)  # `yes` and `true` are one key
                dotted = f"{path}{key_node.value}"  # as written
                if key in first:
                    raise DuplicateKeyError(dotted, first[key].start_mark, key_node.start_mark)
                first[key] = key_node
                children.append((value_node, dotted + "."))
        stack.extend(reversed(children))


class RecipeLoader(UniqueKeyLoader):
    """:class:`UniqueKeyLoader` reading ``1e-3`` as a float as YAML 1.2 does (PyYAML keeps YAML
    1.1, where a float needs a dot: ``1.0e-3``): for what people write, recipes and overrides."""


RecipeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def parse_yaml(text: str, loader: type[UniqueKeyLoader] = RecipeLoader) -> Any:
    """Parse YAML text; a key given twice in one mapping is an error.

    Args:
        text (str): The YAML text.
        loader (type, default RecipeLoader): :class:`RecipeLoader` for what people write;
            :class:`UniqueKeyLoader` (YAML 1.1, as ``yaml.safe_dump`` writes) for the files
            marl_gn writes and reads back.

    Raises:
        DuplicateKeyError: A key given twice (a ``yaml.YAMLError``).
        yaml.YAMLError: Text that is not YAML.

    Example:
        >>> parse_yaml("lr: 1e-3"), parse_yaml("lr: 1e-3", UniqueKeyLoader)
        ({'lr': 0.001}, {'lr': '1e-3'})
    """
    return yaml.load(text, Loader=loader)  # a SafeLoader subclass: no arbitrary objects


def read_yaml(path: str | Path) -> Any:
    """The data of a YAML file that marl_gn wrote (``sweep.yaml``, ``job.yaml``,
    ``stage.yaml``), read as ``yaml.safe_load`` reads it but refusing a key given twice.

    Raises:
        FileFormatError: The file is not YAML, or holds a key twice; the message names the
            line(s).
        OSError: The file cannot be read.
    """
    try:
        return parse_yaml(Path(path).read_text(encoding="utf-8"), UniqueKeyLoader)
    except UnicodeDecodeError as err:
        raise FileFormatError(path, f"not UTF-8 text (byte {err.start})") from None
    except DuplicateKeyError as err:
        raise FileFormatError(path, f"{err}; write each key once") from None
    except yaml.YAMLError as err:
        raise FileFormatError(path, yaml_problem(err)) from None


def yaml_problem(err: yaml.YAMLError) -> str:
    """What is wrong in one line, with the line where PyYAML found it (``... at line 3``)."""
    mark = getattr(err, "problem_mark", None)
    where = f" at line {mark.line + 1}" if mark else ""
    return f"{getattr(err, 'problem', None) or 'invalid YAML'}{where}"

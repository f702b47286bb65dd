"""Loading recipes: YAML files that may extend a base recipe, plus ``key=value`` overrides.

Order of precedence, lowest first: schema defaults, the base recipes named by ``extends``
(recursively), the recipe file, then command-line overrides. Mappings merge key by key; lists and
scalars replace. ``${a.b}`` interpolations (OmegaConf) are resolved before validation.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib.resources
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import yaml
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from marl_gn.config.checks import Command, check_recipe
from marl_gn.config.errors import RecipeError
from marl_gn.config.schema import RecipeConfig
from marl_gn.config.validate import from_dict
from marl_gn.config.yaml_files import DuplicateKeyError, parse_yaml, yaml_problem

EXTENDS = "extends"


RECIPES_ENV = "MARL_GN_RECIPES"
"""Environment variable naming folders of a user's own recipes (``os.pathsep``-separated)."""


RENAMED = {
    "maddpg_spread": "spread_maddpg",
    "ddpg_spread": "spread_ddpg",
    "matd3_spread": "spread_matd3",
    "gn_maddpg_spread": "spread_gn_maddpg",
    "gn_maddpg_pretrained_state": "spread_gn_maddpg_pretrained_state",
    "gn_maddpg_pretrained_action": "spread_gn_maddpg_pretrained_action",
    "maddpg_speaker_listener": "speaker_listener_maddpg",
    "maddpg_tag": "tag_maddpg",
    "maddpg_adversary": "adversary_maddpg",
    "maddpg_push": "push_maddpg",
    "quickstart_paper": "spread_paper",
}
"""Shipped recipes renamed to the one scheme (control: ``TASK_WHAT``, prediction:
``predict_TARGET_MODEL``), old name to new: a name not found is looked up here, so commands and
scripts written before still run (the recipe loaded is the new file, under its new name)."""


def package_recipes() -> Path:
    """The folder of the recipes shipped with the package (``marl_gn/recipes``, package data
    found through :mod:`importlib.resources`, so an installed wheel has them)."""
    return Path(str(importlib.resources.files("marl_gn") / "recipes"))


def recipe_dirs() -> list[Path]:
    """Folders searched for a recipe given by name, first match wins: ``./recipes``, the
    folders of ``$MARL_GN_RECIPES`` in order, then the package's own
    (:func:`package_recipes`)."""
    own = [Path(d) for d in os.environ.get(RECIPES_ENV, "").split(os.pathsep) if d]
    dirs = [Path.cwd() / "recipes", *own, package_recipes()]
    return list(dict.fromkeys(d.resolve() for d in dirs if d.is_dir()))


def available_recipes() -> list[str]:
    """Names of the recipes found in :func:`recipe_dirs`."""
    return sorted({p.stem for d in recipe_dirs() for p in d.glob("*.yaml")})


def resolve_recipe_path(recipe: str | Path, relative_to: Path | None = None) -> Path:
    """The YAML file of ``recipe``: a path, or a name looked up in :func:`recipe_dirs`.

    Raises:
        RecipeError: when nothing is found; the message lists the available recipes.
    """
    name = str(recipe)
    given = [Path(name), Path(name + ".yaml")]
    candidates = [relative_to / c for c in given] if relative_to is not None else []
    candidates += given
    # a bare name is also looked up in the recipe folders, from anywhere (a copied recipe may
    # `extends: base`)
    candidates += [d / c.name for d in recipe_dirs() for c in given if not c.parent.name]
    for path in candidates:
        if path.is_file():
            return path
    if name in RENAMED:
        return resolve_recipe_path(RENAMED[name], relative_to)
    allowed = ", ".join(available_recipes()) or "none"
    raise RecipeError(f"recipe not found (available: {allowed})", source=name)


MAX_VALUES = 100_000
"""The most values a recipe may hold once YAML aliases are expanded (a 2 KB file of nested
aliases can otherwise stand for billions)."""


def _expanded_size(data: Any, limit: int = MAX_VALUES) -> int:
    """Number of values in ``data`` with every alias expanded, counted up to just past ``limit``."""
    sizes: dict[int, int] = {}

    def size(node: Any) -> int:
        if not isinstance(node, dict | list):
            return 1
        if id(node) not in sizes:  # an alias is the same object: count its size once, use it often
            sizes[id(node)] = 0  # a recursive alias counts as one
            children = node.values() if isinstance(node, dict) else node
            total = 1
            for child in children:
                total += size(child)
                if total > limit:
                    break
            sizes[id(node)] = total
        return sizes[id(node)]

    return size(data)


MAX_RECIPE_BYTES = 100_000
"""The largest recipe file read, 100 kB (the shipped recipes and a run's resolved ``recipe.yaml``
are 1-3 kB): a larger file is refused before it is parsed, which takes seconds per MB of plain
keys (a 20 MB file: 45 s and 1 GB) and more for long lists."""


def _size(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 1e6 else f"{n / 1e3:.0f} kB"


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        size = path.stat().st_size
        if size > MAX_RECIPE_BYTES:
            raise RecipeError(
                f"is {_size(size)}, larger than a recipe may be ({_size(MAX_RECIPE_BYTES)}; the "
                "shipped ones are 1-3 kB); give the "
                "recipe file you meant: a recipe holds settings, not data",
                source=str(path),
            )
        data = parse_yaml(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise RecipeError(
            f"not UTF-8 text (byte {err.start}): a recipe is a YAML text file", source=str(path)
        ) from None
    except OSError as err:
        raise RecipeError(f"cannot read: {err.strerror}", source=str(path)) from None
    except DuplicateKeyError as err:  # PyYAML would keep the last silently
        raise RecipeError(f"{err}; write each key once", source=str(path)) from None
    except yaml.YAMLError as err:
        raise RecipeError(yaml_problem(err), source=str(path)) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise RecipeError(
            f"a recipe must be a mapping, got {type(data).__name__}", source=str(path)
        )
    if _expanded_size(data) > MAX_VALUES:
        raise RecipeError(  # not the file's own values: it holds at most MAX_RECIPE_BYTES / 2
            f"its YAML aliases expand to more than {MAX_VALUES:,} values (a recipe holds a few "
            "hundred settings); write the values out, without aliases of aliases",
            source=str(path),
        )
    return data


def _merge(base: dict, update: Mapping, origin: dict[str, str], source: str, prefix="") -> None:
    """Merge ``update`` into ``base`` in place, recording the source of every key it sets."""
    for key, value in update.items():
        dotted = f"{prefix}{key}"
        origin[dotted] = source
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _merge(base[key], value, origin, source, dotted + ".")
        else:
            base[key] = copy.deepcopy(value)


def _load_chain(path: Path, origin: dict[str, str], seen: tuple[Path, ...]) -> dict:
    path = path.resolve()
    if path in seen:
        chain = " -> ".join(p.name for p in (*seen, path))
        raise RecipeError(f"recipes extend each other in a cycle: {chain}", source=str(path))
    data = _read_yaml(path)
    merged: dict = {}
    bases = data.pop(EXTENDS, [])
    if not isinstance(bases, str | list):
        raise RecipeError(
            f"expected a recipe name or a list of them, got {bases!r}",
            source=str(path),
            key=EXTENDS,
        )
    for base in [bases] if isinstance(bases, str) else bases:
        if not isinstance(base, str):
            raise RecipeError(
                "expected a recipe name or a list of them", source=str(path), key=EXTENDS
            )
        base_path = resolve_recipe_path(base, relative_to=path.parent)
        inherited = _load_chain(base_path, origin, (*seen, path))
        inherited.pop("summary", None)  # a recipe's own line, not its bases'
        _merge(merged, inherited, {}, "")
    _merge(merged, data, origin, str(path))
    return merged


def _apply_override(data: dict, override: str, origin: dict[str, str]) -> None:
    source = f"override {override!r}"
    key, sep, text = override.partition("=")
    key = key.strip()
    if not sep or not key:
        raise RecipeError("expected key=value", source=source)
    try:
        value = parse_yaml(text) if text.strip() else ""
    except DuplicateKeyError as err:
        raise RecipeError(
            f"duplicate key {err.key!r}; write each key once", source=source, key=key
        ) from None
    except yaml.YAMLError:
        value = text
    *parents, last = key.split(".")
    node: Any = data
    for i, part in enumerate(parents):
        if isinstance(node, list):
            node = node[_list_index(node, part, ".".join(parents[: i + 1]), source)]
            continue
        if not isinstance(node.get(part), dict | list):
            node[part] = node.get(part, {})
            if not isinstance(node[part], dict | list):
                prefix = ".".join(parents[: i + 1])
                raise RecipeError("is not a mapping or a list", source=source, key=prefix)
        node = node[part]
    if isinstance(node, list):
        node[_list_index(node, last, key, source)] = value
    else:
        node[last] = value
    origin[key] = source


def _list_index(node: list, part: str, key: str, source: str) -> int:
    if not part.lstrip("-").isdigit() or not -len(node) <= int(part) < len(node):
        raise RecipeError(
            f"invalid list index (list has {len(node)} items)", source=source, key=key
        )
    return int(part)


def merge_overrides(*groups: list[str]) -> list[str]:
    """``key=value`` overrides of ``groups`` in order, a key given again replacing the earlier
    one (``load_recipe`` refuses a key given twice).

    Example:
        >>> merge_overrides(["seed=1", "env.num_envs=2"], ["seed=3"])
        ['seed=3', 'env.num_envs=2']
    """
    merged: dict[str, str] = {}
    for group in groups:
        for override in group:
            merged[override.partition("=")[0].strip()] = override
    return list(merged.values())


def recipe_to_dict(config: Any) -> dict[str, Any]:
    """A recipe dataclass as plain YAML-ready data (tuples become lists)."""

    def plain(value: Any) -> Any:
        if isinstance(value, Mapping):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, list | tuple):
            return [plain(v) for v in value]
        return value

    return plain(dataclasses.asdict(config))


def load_recipe(
    recipe: str | Path | Mapping[str, Any],
    overrides: Sequence[str] = (),
    *,
    command: Command | Literal["auto"] | None = None,
    schema: type = RecipeConfig,
) -> Any:
    """Load, merge, override and validate a recipe.

    Each value is checked against the schema (type, bounds, allowed names). Given a ``command``,
    the recipe is also checked as a whole for it (:func:`~marl_gn.config.checks.check_recipe`):
    what loads is then a recipe that the command can run. Every ``marl-gn`` command and the sweep
    load their recipes so; ``command=None`` reads a recipe's parts only (a tool that reads the
    recipe of a finished run, a test of the loader).

    Args:
        recipe (str, Path or mapping): a YAML file, a recipe name from :func:`recipe_dirs`, or
            already-parsed data.
        overrides (sequence of str): ``dotted.key=value`` strings; values are parsed as YAML
            (``3``, ``true``, ``null``, ``[a, b]``); ``key.0=v`` sets an item of a list. A key
            given twice is an error.
        command (str, optional): ``"train"`` or ``"predict"``: also apply that command's
            relation checks; ``"auto"``: the command of :func:`~marl_gn.config.recipe_command`.
        schema (type): the dataclass to build (default :class:`RecipeConfig`).

    Returns:
        An instance of ``schema``. ``name`` defaults to the recipe file's stem.

    Raises:
        RecipeError: one line naming the file or override, the key and what is allowed.

    Example:
        >>> cfg = load_recipe({"env": {"num_agents": 3}}, ["env.num_envs=4", "seed=7"])
        >>> cfg.env.num_agents, cfg.env.num_envs, cfg.seed
        (3, 4, 7)
        >>> load_recipe({}, ["env.num_agent=3"])
        Traceback (most recent call last):
        ...
        marl_gn.config.errors.RecipeError: override 'env.num_agent=3': env.num_agent: unknown key \
(allowed: task, num_agents, backend, num_envs, max_steps, task_kwargs); did you mean 'num_agents'?
    """
    origin: dict[str, str] = {}
    data = recipe_to_dict(schema())
    if isinstance(recipe, Mapping):
        _merge(data, recipe, origin, "recipe")
    else:
        path = resolve_recipe_path(recipe)
        _merge(data, _load_chain(path, origin, ()), {}, "")
        if "name" not in origin and "name" in data:
            data["name"] = path.stem
    given: dict[str, str] = {}
    for override in overrides:
        key = override.partition("=")[0].strip()
        if key in given:  # the last would win silently
            raise RecipeError(
                f"is given twice ({given[key]!r} and {override!r}); give it once",
                source="overrides",
                key=key,
            )
        given[key] = override
        _apply_override(data, override, origin)

    def source_of(key: str) -> str | None:
        parts = key.split(".")
        for end in range(len(parts), 0, -1):
            if (found := origin.get(".".join(parts[:end]))) is not None:
                return found
        return None

    if "${" in yaml.safe_dump(data):
        try:
            data = OmegaConf.to_container(OmegaConf.create(data), resolve=True)
        except OmegaConfBaseException as err:
            problem = str(err).splitlines()[0]
            raise RecipeError(f"interpolation failed: {problem}", source="recipe") from None
    config = from_dict(schema, data, source_of)
    if command is not None and isinstance(config, RecipeConfig):
        check_recipe(config, None if command == "auto" else command)
    return config


def save_recipe(config: Any, path: str | Path) -> Path:
    """Write the resolved recipe as YAML; :func:`load_recipe` of the file gives it back."""
    path = Path(path)
    path.write_text(yaml.safe_dump(recipe_to_dict(config), sort_keys=False))
    return path

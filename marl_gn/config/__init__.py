"""Recipes: a typed, documented schema, YAML loading with ``extends`` and ``key=value`` overrides.

Example:
    >>> from marl_gn.config import load_recipe
    >>> cfg = load_recipe({"seed": 3}, ["env.num_agents=10"])
    >>> cfg.seed, cfg.env.num_agents, cfg.env.task
    (3, 10, 'simple_spread')
"""

from marl_gn.config.checks import (
    check_control,
    check_predict,
    check_recipe,
    check_resume,
    recipe_changes,
    recipe_command,
)
from marl_gn.config.errors import RecipeError
from marl_gn.config.fields import field_docs, setting
from marl_gn.config.loader import (
    RECIPES_ENV,
    available_recipes,
    load_recipe,
    merge_overrides,
    package_recipes,
    recipe_dirs,
    recipe_to_dict,
    resolve_recipe_path,
    save_recipe,
)
from marl_gn.config.registry import Registry
from marl_gn.config.schema import EnvConfig, LoggerConfig, RecipeConfig, RunConfig, WandbConfig
from marl_gn.config.validate import from_dict

__all__ = [
    "RECIPES_ENV",
    "EnvConfig",
    "LoggerConfig",
    "RecipeConfig",
    "RecipeError",
    "Registry",
    "RunConfig",
    "WandbConfig",
    "available_recipes",
    "check_control",
    "check_predict",
    "check_recipe",
    "check_resume",
    "field_docs",
    "from_dict",
    "load_recipe",
    "merge_overrides",
    "package_recipes",
    "recipe_changes",
    "recipe_command",
    "recipe_dirs",
    "recipe_to_dict",
    "resolve_recipe_path",
    "save_recipe",
    "setting",
]

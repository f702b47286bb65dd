"""``marl-gn recipes``: the recipes found in ./recipes, $MARL_GN_RECIPES and the package's, one
line each: name, command, task, algorithm or model, number of agents, and the recipe's summary."""

from __future__ import annotations

import argparse

from marl_gn.config import RecipeError, available_recipes, load_recipe, recipe_command

NAME = "recipes"
HELP = "list the available recipes, one line each"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no arguments


def describe(name: str) -> tuple[str, ...]:
    """``(name, command, task, what learns, N, summary)`` of the recipe ``name``; a recipe that
    does not load says why in place of its summary."""
    try:
        cfg = load_recipe(name, command=None)
    except RecipeError as err:
        return (name, "?", "?", "?", "?", f"does not load: {err}")
    command = recipe_command(cfg)
    what = cfg.control.algorithm if command == "train" else f"{cfg.predict.model.name} predictor"
    n = "default" if cfg.env.num_agents is None else str(cfg.env.num_agents)
    return (name, command, cfg.env.task, what, n, cfg.summary or "(no summary)")


def run(args: argparse.Namespace) -> int:
    rows = [("recipe", "command", "task", "learns", "N", "what it is for")]
    rows += [describe(name) for name in available_recipes()]
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row[:5], widths, strict=True)), row[5])
    return 0

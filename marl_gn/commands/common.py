"""Arguments shared by the subcommands."""

from __future__ import annotations

import argparse


def add_recipe_arguments(parser: argparse.ArgumentParser) -> None:
    """``RECIPE [KEY=VALUE ...]``: a recipe file or name, then dotted overrides."""
    parser.add_argument(
        "recipe", help="recipe file, or a name from recipes/ (see `marl-gn recipes`)"
    )
    parser.add_argument(
        "overrides", nargs="*", metavar="KEY=VALUE", help="dotted overrides, e.g. env.num_agents=10"
    )

"""``marl-gn show RECIPE [KEY=VALUE ...]``: print the resolved recipe."""

from __future__ import annotations

import argparse
import sys

import yaml

from marl_gn.commands.common import add_recipe_arguments
from marl_gn.config import load_recipe, recipe_to_dict

NAME = "show"
HELP = "print the resolved recipe (after extends and overrides)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_recipe_arguments(parser)


def run(args: argparse.Namespace) -> int:
    config = load_recipe(args.recipe, args.overrides, command="auto")
    sys.stdout.write(yaml.safe_dump(recipe_to_dict(config), sort_keys=False))
    return 0

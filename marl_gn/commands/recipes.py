"""``marl-gn recipes``: list the recipes found in ./recipes and the repository's recipes/."""

from __future__ import annotations

import argparse

from marl_gn.config import available_recipes

NAME = "recipes"
HELP = "list the available recipes"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no arguments


def run(args: argparse.Namespace) -> int:
    for name in available_recipes():
        print(name)
    return 0

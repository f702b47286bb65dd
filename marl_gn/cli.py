"""The ``marl-gn`` command.

Subcommands exist only once they work; ``marl-gn --help`` lists them. Recipe errors print one
line and exit with code 2 (add ``--debug`` for the traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

import yaml

from marl_gn import __version__
from marl_gn.config import RecipeError, available_recipes, load_recipe, recipe_to_dict

EXIT_USAGE = 2


def _add_recipe_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recipe", help="recipe file, or a name from recipes/")
    parser.add_argument(
        "overrides", nargs="*", metavar="KEY=VALUE", help="dotted overrides, e.g. env.num_agents=10"
    )


def cmd_show(args: argparse.Namespace) -> int:
    """Print the resolved recipe as YAML."""
    config = load_recipe(args.recipe, args.overrides)
    sys.stdout.write(yaml.safe_dump(recipe_to_dict(config), sort_keys=False))
    return 0


def cmd_recipes(args: argparse.Namespace) -> int:
    """List the recipes found in ./recipes and the repository's recipes/ folder."""
    for name in available_recipes():
        print(name)
    return 0


COMMANDS: dict[str, tuple[Callable[[argparse.Namespace], int], str, bool]] = {
    "show": (cmd_show, "print the resolved recipe (after extends and overrides)", True),
    "recipes": (cmd_recipes, "list the available recipes", False),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``marl-gn``, one subparser per entry of :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(
        prog="marl-gn",
        description="Multi-agent reinforcement learning with Graph Networks (TorchRL).",
    )
    parser.add_argument("--version", action="version", version=f"marl-gn {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (func, help_text, takes_recipe) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=func.__doc__)
        if takes_recipe:
            _add_recipe_args(p)
        p.set_defaults(func=func)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``marl-gn`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except RecipeError as err:
        if args.debug:
            raise
        print(f"marl-gn: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("marl-gn: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

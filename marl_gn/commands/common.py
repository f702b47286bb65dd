"""Arguments shared by the subcommands."""

from __future__ import annotations

import argparse


class IntermixedParser(argparse.ArgumentParser):
    """Lets ``KEY=VALUE`` overrides stand before and after the options, as in
    ``marl-gn train RECIPE --no-progress seed=1`` or ``marl-gn sweep RECIPE --seeds 0-4
    KEY=V1,V2``: a plain parser (Python < 3.13) takes the positionals of the first run only, and
    calls the rest unrecognized."""

    _parsing = False

    def parse_known_args(self, args=None, namespace=None):
        if self._parsing:  # parse_known_intermixed_args calls back here
            return super().parse_known_args(args, namespace)
        self._parsing = True
        try:
            return self.parse_known_intermixed_args(args, namespace)
        finally:
            self._parsing = False


def add_recipe_arguments(parser: argparse.ArgumentParser) -> None:
    """``RECIPE [KEY=VALUE ...]``: a recipe file or name, then dotted overrides (before or after
    the options)."""
    parser.__class__ = IntermixedParser  # a subclass that changes parsing only
    parser.add_argument(
        "recipe", help="recipe file, or a name from recipes/ (see `marl-gn recipes`)"
    )
    parser.add_argument(
        "overrides", nargs="*", metavar="KEY=VALUE", help="dotted overrides, e.g. env.num_agents=10"
    )


def create_run_dir_or_error(cfg, *, resume: bool = False):
    """:func:`marl_gn.runs.create_run_dir`, its refusals as one-line errors."""
    from marl_gn.config import RecipeError
    from marl_gn.runs import create_run_dir

    try:
        return create_run_dir(cfg, resume=resume)
    except FileExistsError as err:
        raise RecipeError(str(err), source="run.dir") from None

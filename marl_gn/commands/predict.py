"""``marl-gn predict RECIPE [KEY=VALUE ...]``: train and evaluate a GN predictor.

Writes to the run folder: ``predictor.pt`` (loadable as the control layer's GN embedding),
``errors.md``/``errors.csv`` (position error at horizons 1, 5, 20 and 100 for the model and the
baselines, under each rollout protocol), ``rollouts.pt``, ``rollout_x.png`` (paper Fig. 5) and
``horizon_errors.png``, beside ``recipe.yaml``, ``metrics.csv`` and ``log.txt``.
"""

from __future__ import annotations

import argparse

from marl_gn.commands.common import add_recipe_arguments, new_run
from marl_gn.config import load_recipe

NAME = "predict"
HELP = "train and evaluate a GN predictor (next state or expert action)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_recipe_arguments(parser)


def run(args: argparse.Namespace) -> int:
    config = load_recipe(args.recipe, args.overrides, command="predict")
    from marl_gn.prediction.train import train_predictor

    with new_run(config) as run_dir:
        print("\n".join(train_predictor(config, run_dir).report()))
    return 0

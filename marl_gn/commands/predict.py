"""``marl-gn predict RECIPE [KEY=VALUE ...]``: train and evaluate a GN predictor.

Writes to the run folder: ``predictor.pt`` (loadable as the control layer's GN embedding),
``errors.md``/``errors.csv`` (position error at horizons 1, 5, 20 and 100 for the model and the
baselines, under each rollout protocol), ``rollouts.pt``, ``rollout_x.png`` (paper Fig. 5) and
``horizon_errors.png``, beside ``recipe.yaml``, ``metrics.csv`` and ``log.txt``. Ctrl-C or
SIGTERM stops it (exit code 130): a run with no metrics row yet is removed, a later one keeps its
folder as it is.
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
    from marl_gn.runs.run_dir import PREDICTOR_FILE

    with new_run(config) as run_dir:
        try:
            print("\n".join(train_predictor(config, run_dir).report()))
        except KeyboardInterrupt:  # (before the first result, new_run removes the folder)
            saved = (run_dir / PREDICTOR_FILE).is_file()
            kept = " and predictor.pt of its last save" if saved else ""
            raise KeyboardInterrupt(
                f"{run_dir} keeps the metrics so far{kept}; predict does not resume: run it again"
            ) from None
    return 0

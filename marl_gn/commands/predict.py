"""``marl-gn predict RECIPE [KEY=VALUE ...]``: train and evaluate a GN predictor.

Writes to the run folder: ``predictor.pt`` (loadable as the control layer's GN embedding),
``errors.md``/``errors.csv`` (position error at horizons 1, 5, 20 and 100 for the model and the
baselines, under each rollout protocol), ``rollouts.pt``, ``rollout_x.png`` (paper Fig. 5) and
``horizon_errors.png``, beside ``recipe.yaml``, ``metrics.csv`` and ``log.txt``.
"""

from __future__ import annotations

import argparse

from marl_gn.commands.common import add_recipe_arguments
from marl_gn.config import load_recipe, recipe_to_dict

NAME = "predict"
HELP = "train and evaluate a GN predictor (next state or expert action)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_recipe_arguments(parser)


def run(args: argparse.Namespace) -> int:
    config = load_recipe(args.recipe, args.overrides)
    from marl_gn.prediction.train import check_recipe

    check_recipe(config)
    from marl_gn.envs import get_task
    from marl_gn.prediction.train import train_predictor
    from marl_gn.tools import MetricLogger, create_run_dir, setup_runtime
    from marl_gn.tools.metrics import run_tags

    setup_runtime(config)
    run_dir = create_run_dir(config)
    e, p = config.env, config.predict
    job = f"predict_{p.target}_{p.model.name}"  # e.g. predict_state_gn: one job type per model
    n = e.num_agents if e.num_agents is not None else get_task(e.task).default_num_agents
    with MetricLogger(
        run_dir,
        config.logger,
        name=config.name,
        hparams=recipe_to_dict(config),
        job_type=job,
        tags=run_tags(e.task, job, backend=e.backend, num_agents=n),
    ) as logger:
        summary = train_predictor(config, run_dir, logger)
    print(f"run folder: {run_dir}")
    for name, value in summary["metrics"].items():
        print(f"  {name}: {value:.4g}")
    for what, where in summary.get("outputs", {}).items():
        print(f"{what}: {where}")
    print(f"predictor: {summary['predictor']}")
    return 0

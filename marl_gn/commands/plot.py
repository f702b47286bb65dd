"""``marl-gn plot RUN_DIR... [--out FILE] [--group-by KEY...] [--metrics NAME...]``: plot runs.

Finds the run folders under each RUN_DIR (at any depth), groups them (by default by algorithm, or
by predictor model for prediction runs, plus task and N where those differ) and draws, per group,
the mean over seeds with a 95% bootstrap confidence band. Training runs: ``eval/return``,
``eval/normalized_score`` and ``eval/collisions`` (those logged) against frames and against
wall-clock time, at FILE (default ``plot.png`` in the current directory) and as SVG beside it.
Prediction runs: position error against the horizon per rollout protocol, at FILE too when there
are no training runs, else at ``<FILE stem>_prediction.png``. The plotted numbers go to
``curves.csv`` beside FILE. With ``--against KEY`` (a numeric recipe key such as
``env.num_agents``) training runs are drawn instead as their final values against KEY, mean over
seeds with 95% error bars: ``eval/normalized_score`` and the training costs ``time/s_per_kframe``
and ``time/update_s_per_kframe`` (log scale) by default. With ``--diagnostics`` training runs
are drawn instead as a grid of their diagnostics against frames (score, Q against the
Monte-Carlo return, TD error, gradient norms, action saturation and spread, exploration scale;
docs/metrics.md), every run's own lines. Prints the files written.
"""

from __future__ import annotations

import argparse

NAME = "plot"
HELP = "plot learning curves and prediction errors of runs: mean over seeds, 95%% bands"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "run_dirs",
        nargs="+",
        metavar="RUN_DIR",
        help="run folder, or a folder holding run folders at any depth",
    )
    parser.add_argument(
        "--out", metavar="FILE", default="plot.png", help="the PNG to write (default: plot.png)"
    )
    parser.add_argument(
        "--group-by",
        nargs="+",
        metavar="KEY",
        default=None,
        help="dotted recipe keys that name a line, e.g. control.algorithm env.num_agents",
    )
    parser.add_argument(
        "--metrics",
        nargs="+",
        metavar="NAME",
        default=None,
        help="learning-curve metrics (default: eval/return, eval/normalized_score, "
        "eval/collisions where logged)",
    )
    parser.add_argument(
        "--against",
        metavar="KEY",
        default=None,
        help="training runs: final values against this numeric recipe key, e.g. env.num_agents "
        "(default metrics: eval/normalized_score, time/s_per_kframe, time/update_s_per_kframe)",
    )
    parser.add_argument(
        "--diagnostics",
        action="store_true",
        help="training runs: a grid of their diagnostics against frames (score, Q against the "
        "Monte-Carlo return, TD error, gradient norms, saturation, action spread, exploration)",
    )
    parser.add_argument(
        "--baselines",
        nargs="*",
        metavar="NAME",
        default=None,
        help="prediction runs: the baselines to draw, e.g. constant_velocity (default: all "
        "that errors.csv holds; the option alone: none)",
    )
    parser.add_argument(
        "--protocols",
        nargs="+",
        metavar="NAME",
        default=None,
        help="prediction runs: the rollout protocols to draw (one_step, given_velocity, "
        "recursive; default: all)",
    )


def run(args: argparse.Namespace) -> int:
    from marl_gn.analysis.plots import plot_runs
    from marl_gn.config import RecipeError
    from marl_gn.io import file_in_the_way
    from marl_gn.runs import setup_logging

    blocked = file_in_the_way(args.out)
    if blocked is not None:  # refused before any run is read
        raise RecipeError(
            f"{blocked} is a file, where a folder is needed; choose another --out, or move the "
            "file away",
            source="--out",
        )
    setup_logging()  # warnings (seeds cut short, runs left out) go to stderr
    written = plot_runs(
        args.run_dirs,
        args.out,
        group_by=args.group_by,
        metrics=args.metrics,
        baselines=args.baselines,
        protocols=args.protocols,
        against=args.against,
        diagnostics=args.diagnostics,
    )
    for path in written:
        print(path)
    return 0

"""``marl-gn sweep RECIPE --seeds 0-4 [KEY=V1,V2 ...]`` or ``marl-gn sweep --summarize SWEEP_DIR``.

Runs the recipe's command (``train`` or ``predict``) at every point of the grid (the cartesian
product of the ``KEY=V1,V2`` sweeps, in Hydra's override grammar) for every seed, through a Hydra
launcher: ``basic`` runs the jobs one after the other, ``joblib`` in parallel processes
(``--jobs N``), ``submitit_local`` and ``submitit_slurm`` through submitit (SLURM). Every point
and seed is checked before any job runs. Writes ``SWEEP_DIR/<point>/seed<S>/`` per run and, at
the end, ``summary.csv`` and ``summary.md``: per point the seeds done and the mean and 95%
interval over seeds of each final metric. Exits with code 1, naming the run folders, when a run
failed; the other runs are kept and summarized.
"""

from __future__ import annotations

import argparse
import sys

from marl_gn.commands.common import IntermixedParser

NAME = "sweep"
HELP = "run a recipe over a grid of overrides and seeds (Hydra launchers) and summarize it"

EXIT_FAILED = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.__class__ = IntermixedParser  # a subclass that changes parsing only
    parser.add_argument(
        "recipe", nargs="?", help="recipe file, or a recipe name (see `marl-gn recipes`)"
    )
    parser.add_argument(
        "overrides",
        nargs="*",
        metavar="KEY=V1,V2",
        help="grid sweeps (control.actor_lr=0.01,0.001; range(3,6)) and fixed KEY=VALUE overrides",
    )
    parser.add_argument(
        "--seeds",
        metavar="SEEDS",
        help="seeds of every point: 0-4, 0,2,5 or 3 (default: the recipe's)",
    )
    parser.add_argument(
        "--launcher",
        default="basic",
        help="Hydra launcher: basic (default: one job after the other, in this process), joblib "
        "(parallel processes), submitit_local, submitit_slurm",
    )
    parser.add_argument(
        "--jobs", type=int, metavar="N", help="jobs at once (joblib, submitit_slurm)"
    )
    parser.add_argument(
        "--dir", metavar="SWEEP_DIR", help="the sweep folder (default runs/sweeps/<name>/<time>)"
    )
    parser.add_argument(
        "--hydra",
        action="append",
        default=[],
        metavar="OVERRIDE",
        help="extra Hydra override, e.g. hydra.launcher.partition=dev (repeatable)",
    )
    parser.add_argument(
        "--summarize", metavar="SWEEP_DIR", help="rebuild the summary of an existing sweep folder"
    )


def run(args: argparse.Namespace) -> int:
    from marl_gn.config import RecipeError
    from marl_gn.sweep.plan import plan_sweep
    from marl_gn.sweep.run import run_sweep
    from marl_gn.sweep.summary import SUMMARY_CSV, SUMMARY_MD, summarize_sweep

    if args.summarize:
        if args.recipe or args.overrides:
            raise RecipeError("give either RECIPE [KEY=V1,V2 ...] or --summarize SWEEP_DIR")
        try:
            summary = summarize_sweep(args.summarize)
        except FileNotFoundError as err:
            raise RecipeError(str(err), source="--summarize") from None
    else:
        if not args.recipe:
            raise RecipeError("give a RECIPE, or --summarize SWEEP_DIR", source="marl-gn sweep")
        plan = plan_sweep(
            args.recipe,
            args.overrides,
            seeds=args.seeds,
            launcher=args.launcher,
            jobs=args.jobs,
            hydra=args.hydra,
        )
        points, seeds = len(plan.points), len(plan.seeds)
        print(
            f"sweep: {plan.num_jobs} runs ({points} points x {seeds} seeds) of marl-gn "
            f"{plan.command} {plan.recipe}, launcher {plan.launcher}",
            flush=True,
        )
        summary = run_sweep(plan, args.dir)
    print(summary.to_markdown(), end="")
    print(f"summary: {summary.sweep_dir / SUMMARY_MD}, {summary.sweep_dir / SUMMARY_CSV}")
    if summary.missing:
        total = sum(len(row.seeds) for row in summary.rows)
        where = ", ".join(str(p) for p in summary.missing)
        print(
            f"marl-gn: error: {len(summary.missing)} of {total} runs not done: {where} "
            "(see job.yaml and log.txt in each)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return 0

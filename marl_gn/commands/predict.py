"""``marl-gn predict RECIPE [KEY=VALUE ...]`` or ``marl-gn predict --resume RUN_DIR``.

Trains and evaluates a GN predictor. Writes to the run folder: ``predictor.pt`` (loadable as the
control layer's GN embedding), ``errors.md``/``errors.csv`` (position error at horizons 1, 5, 20
and 100 for the model and the baselines, under each rollout protocol), ``rollouts.pt``,
``rollout_x.png`` (paper Fig. 5) and ``horizon_errors.png``, beside ``recipe.yaml``,
``metrics.csv``, ``log.txt`` and ``predict_checkpoint.pt`` (the whole state of the run, every
``predict.checkpoint_every`` iterations and at the last). Ctrl-C or SIGTERM in the loop writes
the checkpoint and exits with code 130; ``--resume RUN_DIR`` continues the run and its metrics
file, as the uninterrupted run would have gone on. A run stopped before its first metrics row is
removed.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

from marl_gn.commands.common import (
    add_recipe_arguments,
    create_run_dir_or_error,
    new_run,
    record_resume_changes,
    remove_stale_temporaries,
    run_in,
)
from marl_gn.config import RecipeError, load_recipe, recipe_command

NAME = "predict"
HELP = "train and evaluate a GN predictor (next state or expert action); --resume RUN_DIR continues"
RESUME = "continue with: marl-gn predict --resume"
CHECKPOINT = "predict_checkpoint.pt"  # marl_gn.prediction.checkpoint.CHECKPOINT_FILE, unimported


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_recipe_arguments(parser, resume=True)  # overrides may stand after the options too


def run(args: argparse.Namespace) -> int:
    from marl_gn.runs.signals import exit_at_once_on_second_signal

    with exit_at_once_on_second_signal():  # a second Ctrl-C: one line and exit 130, at once
        if not args.resume:
            if not args.recipe:
                raise RecipeError("give a RECIPE, or --resume RUN_DIR", source="marl-gn predict")
            config = load_recipe(args.recipe, args.overrides, command="predict")
            _check_memory(config)  # before the run folder: a refusal leaves nothing
            with new_run(config) as run_dir, _how_to_resume(run_dir):
                _remove_stale_temporaries(run_dir)
                return _predict(config, run_dir, resume=False)
        config, run_dir, changes = _resumed_recipe(args)
        _check_memory(config)
        with run_in(run_dir), _how_to_resume(run_dir):  # one process per run folder
            _remove_stale_temporaries(run_dir)
            create_run_dir_or_error(config, resume=True)
            if changes:
                _record_changes(config, run_dir, changes)
            return _predict(config, run_dir, resume=True)


def _check_memory(config) -> None:
    """Refuse a recipe whose prediction run cannot fit in memory (estimated, nothing built)."""
    from marl_gn.prediction.memory import check_prediction_memory

    check_prediction_memory(config)


def _predict(config, run_dir: Path, *, resume: bool) -> int:
    from marl_gn.prediction.train import train_predictor

    print("\n".join(train_predictor(config, run_dir, resume=resume).report()))
    return 0


@contextmanager
def _how_to_resume(run_dir: Path) -> Iterator[None]:
    """An interrupt says how to continue when the folder holds a checkpoint (the loop writes one
    before it stops), and what is kept when it has none yet."""
    try:
        yield
    except KeyboardInterrupt as err:
        if str(err):
            raise
        if (run_dir / CHECKPOINT).is_file():
            raise KeyboardInterrupt(f"{RESUME} {run_dir}") from None
        raise KeyboardInterrupt(
            f"{run_dir} keeps the metrics so far; it stopped before its first checkpoint, so "
            "there is nothing to resume: run it again"
        ) from None  # (a run with no metrics row yet: new_run removes it, and says so)


def _remove_stale_temporaries(run_dir: Path) -> None:
    remove_stale_temporaries(run_dir / CHECKPOINT)


def _resumed_recipe(args: argparse.Namespace):
    """The recipe of the run in ``--resume`` with the overrides, its folder and the changes;
    refused before anything is written when the run cannot continue."""
    from marl_gn.prediction.checkpoint import check_prediction_resume
    from marl_gn.runs.run_dir import RECIPE_FILE

    run_dir = Path(args.resume)
    extra = [args.recipe] if args.recipe else []  # a KEY=VALUE where the recipe would stand
    if not (run_dir / RECIPE_FILE).is_file():
        raise RecipeError(
            f"no checkpoint to resume in {run_dir} (no run there: no {RECIPE_FILE}); give the "
            "folder of a run that `marl-gn predict` wrote",
            source="--resume",
        )
    saved = load_recipe(run_dir / RECIPE_FILE)  # its parts only: a train run's is no predict one
    if not (run_dir / CHECKPOINT).is_file() and recipe_command(saved) == "train":
        raise RecipeError(
            f"{run_dir} is a `marl-gn train` run, not a prediction run; continue it with "
            f"`marl-gn train --resume {run_dir}`",
            source="--resume",
        )
    saved = load_recipe(run_dir / RECIPE_FILE, command="predict")
    cfg = load_recipe(run_dir / RECIPE_FILE, [*extra, *args.overrides], command="predict")
    changes = check_prediction_resume(saved, cfg)  # refuses what the checkpoint cannot honour
    _check_checkpoint(cfg, run_dir)
    return replace(cfg, run=replace(cfg.run, dir=str(run_dir))), run_dir, changes


def _check_checkpoint(cfg, run_dir: Path) -> None:
    """Refuse a run folder without a checkpoint (in use by a run that has not written its first
    one yet: the lock's message names the process; or left by a run stopped before it), and a
    resume with nothing to do."""
    from marl_gn.prediction.checkpoint import check_iterations_left
    from marl_gn.runs.lock import RunLock
    from marl_gn.runs.run_dir import RECIPE_FILE

    if not (run_dir / CHECKPOINT).is_file():
        with RunLock(run_dir):  # RunInUseError: another process trains into it
            pass
        raise RecipeError(
            f"no checkpoint to resume in {run_dir}: the run stopped before its first checkpoint "
            f"(predict.checkpoint_every: {cfg.predict.checkpoint_every}), so there is nothing "
            f"to continue; start it again with `marl-gn predict {run_dir / RECIPE_FILE} "
            "run.dir=<a new folder>`",
            source="--resume",
        )
    check_iterations_left(cfg, run_dir, _iteration(run_dir))


def _iteration(run_dir: Path) -> int:
    """The iteration of the run's checkpoint (mapped: the counters without reading the data)."""
    from marl_gn.prediction.checkpoint import load_prediction_checkpoint

    state = load_prediction_checkpoint(run_dir / CHECKPOINT, mmap=True)
    return int(state["counters"]["iteration"])


def _record_changes(cfg, run_dir: Path, changes) -> None:
    """Write the resumed run's recipe, with a comment line per change and the iteration it
    took."""
    record_resume_changes(cfg, run_dir, changes, at=f"iteration {_iteration(run_dir)}")

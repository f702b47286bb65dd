"""``marl-gn train RECIPE [KEY=VALUE ...]`` or ``marl-gn train --resume RUN_DIR``.

Trains the recipe's control algorithm (``control.algorithm``: ddpg, maddpg or gn_maddpg) with a
progress bar (frames, frames per second, episode return), writes the run folder (recipe, metrics,
checkpoint, learning-curve plot) and ends by printing where they are. Ctrl-C writes a checkpoint
and exits with code 130; ``--resume RUN_DIR`` continues the run and its metrics file.
"""

from __future__ import annotations

import argparse
import sys
import warnings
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
from marl_gn.config import RecipeError, check_resume, load_recipe

NAME = "train"
HELP = "train a control recipe (DDPG, MADDPG, GN-MADDPG); --resume RUN_DIR continues a run"

EXIT_FAILED = 1
EXIT_INTERRUPTED = 130
RESUME = "continue with: marl-gn train --resume"
CHECKPOINT = "checkpoint.pt"  # marl_gn.control.CHECKPOINT_FILE, read without the control layer


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_recipe_arguments(parser, resume=True)  # overrides may stand after the options too
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    from marl_gn.runs.signals import exit_at_once_on_second_signal

    warnings.filterwarnings(
        "ignore", message=".*torch.jit.script.* is deprecated"
    )  # torchrl import
    with exit_at_once_on_second_signal():  # a second Ctrl-C: one line and exit 130, at once
        if not args.resume:
            if not args.recipe:
                raise RecipeError("give a RECIPE, or --resume RUN_DIR", source="marl-gn train")
            cfg = load_recipe(args.recipe, args.overrides, command="train")  # before the folder
            _check_training(cfg)
            with new_run(cfg) as run_dir, _how_to_resume(cfg, run_dir):
                _remove_stale_temporaries(run_dir)
                return _train(cfg, run_dir, args)
        cfg, run_dir, changes = _resumed_recipe(args)
        # one process per run folder (released however this one ends)
        with run_in(run_dir), _how_to_resume(cfg, run_dir):
            _remove_stale_temporaries(run_dir)
            create_run_dir_or_error(cfg, resume=True)
            if changes:
                _record_changes(cfg, run_dir, changes)
            return _train(cfg, run_dir, args)


@contextmanager
def _how_to_resume(cfg, run_dir: Path) -> Iterator[None]:
    """An interrupt outside the loop's checkpoint-and-stop (start-up, final evaluation, a
    prediction stage) says how to continue, when the folder holds something to resume."""
    try:
        yield
    except KeyboardInterrupt as err:
        staged = bool(cfg.control.embedding.pretrain.recipe)  # resumes by its stages
        if str(err) or not (staged or (run_dir / CHECKPOINT).is_file()):
            raise
        raise KeyboardInterrupt(f"{RESUME} {run_dir}") from None


def _remove_stale_temporaries(run_dir: Path) -> None:
    remove_stale_temporaries(run_dir / CHECKPOINT)


def _resumed_recipe(args: argparse.Namespace):
    from marl_gn.control import CHECKPOINT_FILE
    from marl_gn.runs.run_dir import RECIPE_FILE

    run_dir = Path(args.resume)
    extra = [args.recipe] if args.recipe else []
    if not (run_dir / RECIPE_FILE).is_file():
        raise RecipeError(
            f"no checkpoint to resume in {run_dir} (no run there: no {RECIPE_FILE}); give the "
            "folder of a run that `marl-gn train` wrote",
            source="--resume",
        )
    saved = load_recipe(run_dir / RECIPE_FILE, command="train")
    cfg = load_recipe(run_dir / RECIPE_FILE, [*extra, *args.overrides], command="train")
    changes = check_resume(saved, cfg)  # refuses what the checkpoint cannot honour
    staged = bool(cfg.control.embedding.pretrain.recipe)  # may stop before a checkpoint
    if not staged and not (run_dir / CHECKPOINT_FILE).is_file():
        _no_checkpoint_to_resume(cfg, run_dir)
    cfg = replace(cfg, run=replace(cfg.run, dir=str(run_dir)))
    _check_training(cfg, run_dir, resume=True)  # frames left, stages not run yet
    return cfg, run_dir, changes


def _check_training(cfg, run_dir: Path | None = None, *, resume: bool = False) -> None:
    """What the pipeline would refuse before its first stage, and a run that cannot fit in
    memory, refused before anything is written or built (:func:`marl_gn.pipeline.check_training`,
    :func:`marl_gn.control.memory.check_memory`)."""
    from marl_gn.control.memory import check_memory
    from marl_gn.pipeline import check_training

    check_training(cfg, run_dir, resume=resume)
    check_memory(cfg)


def _no_checkpoint_to_resume(cfg, run_dir: Path) -> None:
    """Refuse a run folder without a checkpoint: in use by a run that has not written its first
    one yet (the lock's message names the process), or left by a run stopped before it."""
    from marl_gn.runs.lock import RunLock
    from marl_gn.runs.run_dir import RECIPE_FILE

    with RunLock(run_dir):  # RunInUseError: another process trains into it
        pass
    raise RecipeError(
        f"no checkpoint to resume in {run_dir}: the run stopped before its first checkpoint "
        f"(control.checkpoint.every_frames: {cfg.control.checkpoint.every_frames}), so there is "
        f"nothing to continue; start it again with `marl-gn train {run_dir / RECIPE_FILE} "
        "run.dir=<a new folder>`",
        source="--resume",
    )


def _record_changes(cfg, run_dir: Path, changes) -> None:
    """Write the resumed run's recipe, with a comment line per change and the frame it took."""
    from marl_gn.control import CHECKPOINT_FILE, load_checkpoint

    frame = 0
    if (run_dir / CHECKPOINT_FILE).is_file():  # mmap: the counters without reading the buffer
        frame = int(load_checkpoint(run_dir / CHECKPOINT_FILE, mmap=True)["counters"]["frames"])
    record_resume_changes(cfg, run_dir, changes, at=f"frame {frame}")


def _train(cfg, run_dir: Path, args: argparse.Namespace) -> int:
    from marl_gn.analysis.plots import plot_learning_curve
    from marl_gn.control import CHECKPOINT_FILE, NonFiniteLossError
    from marl_gn.envs import NonFiniteActionError
    from marl_gn.pipeline import train_recipe

    try:
        result = train_recipe(cfg, run_dir, resume=bool(args.resume), progress=not args.no_progress)
    except (NonFiniteLossError, NonFiniteActionError) as err:  # nothing non-finite is stored
        checkpoint = run_dir / CHECKPOINT_FILE
        where = (
            f"the last good checkpoint is {checkpoint}"
            if checkpoint.is_file()
            else "no checkpoint was written before it (control.checkpoint.every_frames)"
        )
        print(f"marl-gn: error: {err}; {where}", file=sys.stderr)
        return EXIT_FAILED
    plot = plot_learning_curve(run_dir)
    print("\n".join(result.report()))
    if plot is not None:
        print(f"plot:    {plot}")
    print(f"checkpoint: {run_dir / CHECKPOINT_FILE}")
    if result.interrupted:
        print(f"marl-gn: interrupted; {RESUME} {run_dir}", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0

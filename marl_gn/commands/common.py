"""Arguments shared by the subcommands."""

from __future__ import annotations

import argparse
import logging
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from marl_gn.errors import MarlGnError, os_error
from marl_gn.interrupts import deferred_interrupts

log = logging.getLogger("marl_gn")


def plain(text: str | None) -> str | None:
    """``text`` without reStructuredText markup, for the terminal: ````x```` and ```x``` as x,
    ``:func:`~a.b.c``` as c, ``:mod:`a.b``` as a.b.

    Example:
        >>> plain("reads ``recipe.yaml`` (:func:`~marl_gn.config.load_recipe`, `marl-gn show`)")
        'reads recipe.yaml (load_recipe, marl-gn show)'
    """
    if text is None:
        return None
    text = re.sub(r":\w+:`~[\w.]*?\.?(\w+)`", r"\1", text)  # :func:`~a.b.c` -> c
    text = re.sub(r":\w+:`([^`]+)`", r"\1", text)
    return re.sub(r"``?([^`]+?)``?", r"\1", text)


class PlainParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose arguments' help is :func:`plain` text, and which keeps its
    subcommands' parsers by name in ``commands`` (:mod:`marl_gn.cli_reference` prints them)."""

    commands: dict[str, argparse.ArgumentParser]

    def add_argument(self, *args, **kwargs):
        if kwargs.get("help") not in (None, argparse.SUPPRESS):
            kwargs["help"] = plain(kwargs["help"])
        return super().add_argument(*args, **kwargs)


class IntermixedParser(PlainParser):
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


def add_recipe_arguments(parser: argparse.ArgumentParser, *, resume: bool = False) -> None:
    """``RECIPE [KEY=VALUE ...]``: a recipe file or name, then dotted overrides (before or after
    the options); with ``resume``, the recipe is optional beside ``--resume RUN_DIR``."""
    parser.__class__ = IntermixedParser  # a subclass that changes parsing only
    parser.add_argument(
        "recipe",
        nargs="?" if resume else None,
        help="recipe file, or a recipe name (see `marl-gn recipes`)",
    )
    parser.add_argument(
        "overrides", nargs="*", metavar="KEY=VALUE", help="dotted overrides, e.g. env.num_agents=10"
    )
    if resume:
        parser.add_argument(
            "--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR from its checkpoint"
        )


def remove_stale_temporaries(checkpoint: Path) -> None:
    """Remove what a write of ``checkpoint`` killed half way left beside it, saying so."""
    from marl_gn.io import remove_stale_temporaries as remove

    for stale in remove(checkpoint):
        logging.getLogger("marl_gn").info("removed %s, left by a killed write", stale)


def record_resume_changes(cfg, run_dir: Path, changes, at: str) -> None:
    """Write a resumed run's recipe, keeping its comment lines and adding one per change, e.g.
    ``# resumed at frame 200: control.total_frames: 300 -> 400`` (``at="frame 200"``)."""
    from marl_gn.config import save_recipe
    from marl_gn.runs.run_dir import RECIPE_FILE

    path = run_dir / RECIPE_FILE
    notes = [line for line in path.read_text().splitlines() if line.startswith("#")]  # kept
    notes += [f"# resumed at {at}: {k}: {a!r} -> {b!r}" for k, a, b in changes]
    save_recipe(cfg, path)
    path.write_text("\n".join(notes) + "\n" + path.read_text())


def create_run_dir_or_error(cfg, *, resume: bool = False) -> Path:
    """:func:`marl_gn.runs.create_run_dir`, its refusals as one-line errors."""
    from marl_gn.config import RecipeError
    from marl_gn.runs import create_run_dir

    try:
        return create_run_dir(cfg, resume=resume)
    except OSError as err:
        if isinstance(err, FileExistsError) and err.errno is None:  # create_run_dir's refusal
            raise RecipeError(str(err), source="run.dir") from None
        error = os_error(err, "cannot create the run folder")
        if error is None:
            raise
        source = "run.dir" if cfg.run.dir is not None else "run.root"
        raise RecipeError(str(error), source=source) from None


@contextmanager
def new_run(cfg) -> Iterator[Path]:
    """Create the run folder of ``cfg`` and hold its lock for the ``with`` block; a run that ends
    in an expected error (or Ctrl-C) before it wrote any result leaves no folder behind.

    Unexpected errors keep the folder, with their traceback in its ``log.txt``. A signal while
    the folder is made waits until it is whole (:func:`marl_gn.interrupts.deferred_interrupts`).
    """
    from marl_gn.runs.run_dir import first_missing

    run_dir = created = None
    try:
        with deferred_interrupts():
            created = first_missing(cfg.run.dir or Path(cfg.run.root) / cfg.name)  # before it is
            run_dir = create_run_dir_or_error(cfg)
            if cfg.run.dir is None and created is None:  # <run.root>/<name> was there
                created = run_dir
        with run_in(run_dir, created=created, new=True):
            yield run_dir
    except KeyboardInterrupt:  # before run_in held the folder: remove it all the same
        if run_dir is not None and (removed := _remove_unstarted(run_dir, created)):
            raise removed from None
        raise


@contextmanager
def run_in(run_dir: Path, *, created: Path | None = None, new: bool = False) -> Iterator[Path]:
    """Hold the lock of ``run_dir`` for the ``with`` block (refused when another process holds
    it); an error is logged to the run's ``log.txt`` with its traceback when it is unexpected,
    and a ``new`` run that has no result when it fails or is interrupted is removed
    (:func:`marl_gn.runs.run_dir.remove_unstarted_run`): its ``KeyboardInterrupt`` then says so,
    for the command's ``marl-gn: interrupted; ...`` line."""
    from marl_gn.runs.lock import RunInUseError, RunLock

    try:
        with RunLock(run_dir):
            yield run_dir
    except RunInUseError:
        raise
    except (MarlGnError, KeyboardInterrupt) as err:
        removed = _remove_unstarted(run_dir, created) if new else None
        if removed is not None and isinstance(err, KeyboardInterrupt):
            raise removed from None
        raise
    except Exception as err:
        if new and isinstance(err, OSError) and os_error(err) is not None:
            _remove_unstarted(run_dir, created)
        else:
            log_to_files("unexpected error, the run folder is kept", err)
        raise


def _remove_unstarted(run_dir: Path, created: Path | None) -> KeyboardInterrupt | None:
    """:func:`marl_gn.runs.run_dir.remove_unstarted_run`, whole whatever signal comes; the
    interrupt that says what it removed, ``None`` when it removed nothing."""
    from marl_gn.runs.run_dir import remove_unstarted_run

    with deferred_interrupts():
        if not remove_unstarted_run(run_dir, created):
            return None
    log.debug("removed %s: the run never started", run_dir)
    what = run_dir if created is not None else f"what it wrote in {run_dir}"
    return KeyboardInterrupt(f"the run had no result yet: removed {what}")


def log_to_files(message: str, err: BaseException) -> None:
    """Write ``message`` and ``err``'s traceback to the ``marl_gn`` log's files only (the
    command prints the traceback on stderr itself)."""
    record = log.makeRecord(
        log.name, logging.ERROR, __file__, 0, message, None, (type(err), err, err.__traceback__)
    )
    for handler in log.handlers:
        if isinstance(handler, logging.FileHandler):
            handler.handle(record)

"""The run folder: one per run, holding the resolved recipe, metrics, log file and checkpoints."""

from __future__ import annotations

import logging
import shutil
import sys
from datetime import datetime
from pathlib import Path

from marl_gn.config import RecipeConfig, save_recipe

RECIPE_FILE = "recipe.yaml"
METRICS_FILE = "metrics.csv"
LOG_FILE = "log.txt"
VIDEO_DIR = "videos"  # evaluation videos (marl-gn train with control.eval.video, evaluate --video)
PRETRAIN_DIR = "pretrain"  # a control run's prediction stage (control.embedding.pretrain)
PREDICTOR_FILE = "predictor.pt"  # the checkpoint that marl-gn predict writes

log = logging.getLogger("marl_gn")


def timestamped_dir(parent: str | Path, now: datetime | None = None) -> Path:
    """``parent/<YYYYmmdd-HHMMSS>``, with a ``-1``, ``-2``... suffix when that folder exists.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     now = datetime(2026, 1, 2, 3, 4, 5)
        ...     first = timestamped_dir(d, now)
        ...     first.mkdir()
        ...     first.name, timestamped_dir(d, now).name
        ('20260102-030405', '20260102-030405-1')
    """
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    base = Path(parent) / stamp
    path, i = base, 0
    while path.exists():
        i += 1
        path = base.with_name(f"{stamp}-{i}")
    return path


def run_dir_for(config: RecipeConfig, now: datetime | None = None) -> Path:
    """The folder a run of ``config`` writes to: ``run.dir`` or ``<run.root>/<name>/<timestamp>``.

    A timestamp already taken gets a ``-1``, ``-2``... suffix, so two runs never share a folder.
    """
    if config.run.dir is not None:
        return Path(config.run.dir)
    return timestamped_dir(Path(config.run.root) / config.name, now)


def create_run_dir(config: RecipeConfig, *, resume: bool = False) -> Path:
    """Create the run folder, write ``recipe.yaml`` and send the ``marl_gn`` log to ``log.txt``.

    Args:
        config (RecipeConfig): the resolved recipe.
        resume (bool, default False): the folder already holds a run to continue; its recipe is
            kept and the log file is appended to.

    Returns:
        The run folder.

    Raises:
        FileExistsError: ``run.dir`` holds another run and ``resume`` is False, or files of a
            run (``metrics.csv``, ``checkpoint.pt``) without its ``recipe.yaml``.
    """
    path = run_dir_for(config)
    if (path / RECIPE_FILE).exists() and not resume:
        raise FileExistsError(f"{path} already holds a run; choose another run.dir or resume it")
    stray = [f for f in (METRICS_FILE, "checkpoint.pt") if (path / f).exists()]
    if stray and not (path / RECIPE_FILE).exists():
        raise FileExistsError(
            f"{path} holds {', '.join(stray)} but no {RECIPE_FILE}: not a run to continue nor an "
            "empty folder; choose another run.dir"
        )
    path.mkdir(parents=True, exist_ok=True)
    if not resume:
        save_recipe(config, path / RECIPE_FILE)
    setup_logging(path / LOG_FILE)
    log.info("run folder: %s", path)
    return path


NOTE_PREFIX = "# note: "
"""The comment lines at the top of a run's ``recipe.yaml`` that record a setting the run honoured
differently than the recipe says (a loaded embedding's inputs, its number of agents)."""


def add_recipe_notes(path: str | Path, notes: list[str]) -> None:
    """Write ``notes`` at the top of the recipe file ``path``, one comment line each, after the
    comment lines already there; YAML readers skip them. Nothing when ``path`` is not a file.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     path = Path(d) / RECIPE_FILE
        ...     _ = path.write_text("seed: 0")
        ...     add_recipe_notes(path, ["env.num_agents: trained with 6 agents"])
        ...     print(path.read_text().strip())
        # note: env.num_agents: trained with 6 agents
        seed: 0
    """
    path = Path(path)
    if not path.is_file() or not notes:
        return
    lines = path.read_text().splitlines()
    head = next((i for i, line in enumerate(lines) if not line.startswith("#")), len(lines))
    lines[head:head] = [NOTE_PREFIX + note for note in notes]
    path.write_text("\n".join(lines) + "\n")


def first_missing(path: str | Path) -> Path | None:
    """The outermost folder of ``path`` (itself included) that does not exist yet: what creating
    ``path`` will create. ``None`` when ``path`` exists."""
    path = Path(path).absolute()
    missing = None
    while not path.exists():
        missing, path = path, path.parent
    return missing


def run_has_results(path: str | Path) -> bool:
    """Whether the run in ``path`` produced something to keep: a ``.pt`` file (checkpoint,
    predictor) or a whole row of ``metrics.csv`` (a line cut by a kill is none), in the folder or
    a stage's folder below it."""
    path = Path(path)
    if any(path.rglob("*.pt")):
        return True
    for metrics in path.rglob(METRICS_FILE):
        with open(metrics, "rb") as f:
            if sum(line.endswith(b"\n") for line in f) > 1:  # a header and a whole row
                return True
    return False


def remove_unstarted_run(path: str | Path, created: Path | None) -> bool:
    """Remove what a run that never started left: the whole folder when this process created it
    (``created``, from :func:`first_missing` before :func:`create_run_dir`), else only the files
    :func:`create_run_dir` writes. Nothing is removed when the run has results.

    Returns:
        bool: Whether something was removed.
    """
    path = Path(path)
    if not path.is_dir() or run_has_results(path):
        return False
    setup_logging(None)  # close log.txt
    if created is None:  # the folder was there before (an empty run.dir): leave it as it was
        for name in (RECIPE_FILE, LOG_FILE, ".lock"):
            (path / name).unlink(missing_ok=True)
        return True
    shutil.rmtree(path, ignore_errors=True)
    parent = path.absolute().parent  # folders made on the way (<run.root>/<name>), when empty
    while parent == created or created in parent.parents:
        try:
            parent.rmdir()
        except OSError:  # another run is in it
            break
        parent = parent.parent
    return True


class _StderrHandler(logging.StreamHandler):
    """A stream handler that writes to ``sys.stderr`` as it is at each record.

    Progress bars, W&B's console capture and test runners replace ``sys.stderr``; a handler that
    kept the object of the moment it was made would write to a closed stream later.
    """

    def __init__(self) -> None:
        super().__init__()

    @property
    def stream(self):  # type: ignore[override]
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        del value


def setup_logging(log_file: Path | None = None, *, level: int = logging.INFO) -> None:
    """Log ``marl_gn`` messages to stderr and, when given, to ``log_file`` (appending)."""
    log.setLevel(level)
    log.propagate = False
    fmt = logging.Formatter("%(asctime)s %(levelname)s %(message)s", "%Y-%m-%d %H:%M:%S")
    for handler in list(log.handlers):
        log.removeHandler(handler)
        handler.close()
    handlers: list[logging.Handler] = [_StderrHandler()]
    if log_file is not None:
        handlers.append(logging.FileHandler(log_file, mode="a"))
    for handler in handlers:
        handler.setFormatter(fmt)
        log.addHandler(handler)

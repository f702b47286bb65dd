"""The metric logger facade used by every ``marl-gn`` command.

Metrics always go to the run folder's ``metrics.csv`` (one row per metric and step:
``step,metric,value,wall_time``, flushed at every call, so a crash loses nothing). A last line
without its line end is a row that a kill cut short: every reader (:func:`read_metrics`, and the
logger continuing a file) leaves it out and says so in one warning, never parses it.
Weights & Biases and TensorBoard are added through TorchRL's loggers. Names follow one scheme,
checked here: ``train/...``, ``eval/...``, ``final/...``, ``predict/...`` and ``time/...`` (see
``docs/metrics.md``).
Videos (:meth:`MetricLogger.log_video`) and the final summary (:meth:`MetricLogger.set_summary`)
go to W&B only; runs there are grouped by recipe, with a job type and tags (:func:`run_tags`).
"""

from __future__ import annotations

import csv
import io
import logging
import math
import re
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from marl_gn.config import LoggerConfig
from marl_gn.errors import FileFormatError
from marl_gn.runs.run_dir import METRICS_FILE
from marl_gn.runs.wandb_mode import resolve_wandb_mode

PREFIXES = ("train", "eval", "final", "predict", "time")
FINAL_EVALUATION = "final/"
"""The final evaluation of a training run: ``final/<name>`` for the evaluation's ``eval/<name>``,
on ``control.eval.final_episodes`` episodes."""
_NAME = re.compile(rf"^({'|'.join(PREFIXES)})/[A-Za-z0-9_.\-/]+$")
CSV_COLUMNS = ("step", "metric", "value", "wall_time")

log = logging.getLogger("marl_gn")


def check_metric_name(name: str) -> str:
    """Return ``name`` if it follows the naming scheme, else raise ``ValueError``.

    Example:
        >>> check_metric_name("train/loss_actor")
        'train/loss_actor'
        >>> check_metric_name("loss")
        Traceback (most recent call last):
        ...
        ValueError: metric name 'loss' must start with one of train/, eval/, final/, predict/, time/
    """
    if not _NAME.match(name):
        allowed = ", ".join(f"{p}/" for p in PREFIXES)
        raise ValueError(f"metric name {name!r} must start with one of {allowed}")
    return name


def read_metrics(path: str | Path) -> dict[str, list[tuple[int, float]]]:
    """Read a ``metrics.csv`` (or the run folder holding it) into ``{metric: [(step, value)]}``.

    A last line without its line end (a row cut by a kill while it was written) is left out,
    with one warning per file.

    Raises:
        FileFormatError: The file is not a metrics file: another header, a row that is not
            ``step,metric,value,wall_time`` (the message names its line), or not UTF-8.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     lines = ["step,metric,value,wall_time", "10,eval/return,-20.716,1.0", "20,eval/ret"]
        ...     _ = Path(d, METRICS_FILE).write_text("\\n".join(lines))  # the last line cut
        ...     read_metrics(d)
        {'eval/return': [(10, -20.716)]}
    """
    path = Path(path)
    if path.is_dir():
        path = path / METRICS_FILE
    out: dict[str, list[tuple[int, float]]] = {}
    for step, metric, value, _ in read_metric_rows(path):
        out.setdefault(metric, []).append((int(step), float(value)))
    return out


_WARNED: set[Path] = set()  # the files whose cut last line was reported, once each


def read_metric_rows(path: str | Path) -> list[list[str]]:
    """The whole rows of a ``metrics.csv`` below its header, checked, as the strings it holds.

    Raises:
        FileFormatError: As :func:`read_metrics`.
    """
    path = Path(path)
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end < len(data):  # the last line has no line end: a write cut short
        if path.resolve() not in _WARNED:
            _WARNED.add(path.resolve())
            log.warning(
                "%s: its last line has no line end (a row cut short when the run was stopped): "
                "left out (%d bytes)",
                path,
                len(data) - end,
            )
        data = data[:end]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise FileFormatError(
            path, f"is not a metrics file: not UTF-8 text (byte {err.start}); {_REMEDY}"
        ) from None
    rows = [row for row in csv.reader(io.StringIO(text, newline="")) if row]
    if not rows:  # empty, or its header was cut
        return []
    if tuple(rows[0]) != CSV_COLUMNS:
        raise FileFormatError(
            path,
            f"is not a metrics file: its first line is {_shown(rows[0])}, not "
            f"{','.join(CSV_COLUMNS)}; {_REMEDY}",
        )
    for n, row in enumerate(rows[1:], start=2):
        if not _is_row(row):
            raise FileFormatError(
                path,
                f"line {n} is not a metrics row ({','.join(CSV_COLUMNS)}): {_shown(row)}; "
                "remove or fix that line (marl-gn writes whole rows only)",
            )
    return rows[1:]


_REMEDY = "give the metrics.csv that marl-gn wrote, or leave this run out"


def _is_row(row: list[str]) -> bool:
    if len(row) != len(CSV_COLUMNS) or not row[1]:
        return False
    try:
        int(row[0]), float(row[2])
    except ValueError:
        return False
    return True


def _shown(row: list[str]) -> str:
    text = ",".join(row)
    return repr(text if len(text) <= 80 else text[:77] + "...")


def run_tags(task: str, *labels: str, backend: str, num_agents: int | None) -> list[str]:
    """The W&B tags of a run: the task, ``labels`` (algorithm or predictor), backend and N.

    Example:
        >>> run_tags("simple_spread", "gn_maddpg", backend="pettingzoo", num_agents=3)
        ['simple_spread', 'gn_maddpg', 'pettingzoo', 'N=3']
    """
    tags = [task, *labels, backend]
    return tags if num_agents is None else [*tags, f"N={num_agents}"]


class MetricLogger:
    """Log scalar metrics of a run to CSV, and to W&B and TensorBoard when selected.

    Args:
        run_dir (str or Path): the run folder (created if missing).
        config (LoggerConfig): which backends, W&B settings.
        name (str): the run's name (W&B run name, TensorBoard experiment).
        hparams (mapping, optional): the resolved recipe, stored as the W&B config.
        resume_step (int, optional): continue an existing ``metrics.csv``, dropping rows logged
            after this step (they were not covered by the checkpoint being resumed).
        wandb_id (str, optional): W&B run id to continue.
        job_type (str, optional): W&B job type, the second grouping of the dashboard after the
            group (``marl-gn train``: the algorithm; ``marl-gn predict``: target and model).
        tags (sequence of str, default ()): W&B tags added to ``logger.wandb.tags``
            (:func:`run_tags`).

    Example:
        >>> import tempfile
        >>> from marl_gn.config import LoggerConfig
        >>> with tempfile.TemporaryDirectory() as d:
        ...     with MetricLogger(d, LoggerConfig(console=False), name="demo") as logger:
        ...         logger.log({"train/loss": 0.5, "time/fps": 100.0}, step=10)
        ...     read_metrics(d)
        {'train/loss': [(10, 0.5)], 'time/fps': [(10, 100.0)]}
    """

    def __init__(
        self,
        run_dir: str | Path,
        config: LoggerConfig,
        *,
        name: str,
        hparams: Mapping[str, Any] | None = None,
        resume_step: int | None = None,
        wandb_id: str | None = None,
        job_type: str | None = None,
        tags: Sequence[str] = (),
    ):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.config = config
        self.csv_path = self.run_dir / METRICS_FILE
        if self.csv_path.exists():
            self._continue(resume_step)
        new_file = not self.csv_path.exists() or self.csv_path.stat().st_size == 0
        self._file = self.csv_path.open("a", newline="")
        self._csv = csv.writer(self._file)
        if new_file:
            self._csv.writerow(CSV_COLUMNS)
            self._file.flush()
        self.wandb = None
        self.wandb_mode = None
        self.tensorboard = None
        if "wandb" in config.backends:
            self._start_wandb(name, hparams, wandb_id, job_type, tags)
        if "tensorboard" in config.backends:
            from torchrl.record.loggers import TensorboardLogger

            self.tensorboard = TensorboardLogger(exp_name=name, log_dir=str(self.run_dir / "tb"))

    def _start_wandb(
        self,
        name: str,
        hparams: Mapping | None,
        wandb_id: str | None,
        job_type: str | None,
        tags: Sequence[str],
    ) -> None:
        from torchrl.record.loggers import WandbLogger

        cfg = self.config.wandb
        self.wandb_mode = resolve_wandb_mode(cfg.mode)
        self.wandb = WandbLogger(
            exp_name=name,
            offline=self.wandb_mode == "offline",
            save_dir=str(self.run_dir),
            id=wandb_id,
            project=cfg.project,
            entity=cfg.entity,
            group=cfg.group or name,
            job_type=job_type,
            tags=list(dict.fromkeys([*cfg.tags, *tags])),
            config=dict(hparams or {}),
            mode=self.wandb_mode,
            log_env_packages=False,
        )
        log.info("W&B run %s (%s)", self.wandb_run_id, self.wandb_mode)

    @property
    def wandb_run_id(self) -> str | None:
        """The W&B run id (store it in checkpoints to resume the same W&B run)."""
        return None if self.wandb is None else self.wandb.experiment.id

    def _continue(self, step: int | None) -> None:
        """Keep the whole rows of the existing file (those at or before ``step`` when given):
        a row cut by a kill would otherwise join the next one written."""
        rows = read_metric_rows(self.csv_path)
        kept = rows if step is None else [r for r in rows if int(r[0]) <= step]
        whole = self.csv_path.read_bytes().endswith(b"\n") or self.csv_path.stat().st_size == 0
        if len(kept) == len(rows) and whole:
            return
        tmp = self.csv_path.with_suffix(".tmp")
        with tmp.open("w", newline="") as f:
            csv.writer(f).writerows([CSV_COLUMNS, *kept])
        tmp.replace(self.csv_path)

    def log(self, metrics: Mapping[str, float | int | torch.Tensor], step: int) -> None:
        """Log scalar ``metrics`` at ``step`` (frames or iterations) to every backend.

        Raises:
            ValueError: a name outside the scheme, or a value that is not a scalar.
        """
        values = {}
        for name, value in metrics.items():
            check_metric_name(name)
            if isinstance(value, torch.Tensor):
                if value.numel() != 1:
                    raise ValueError(f"metric {name!r} must be a scalar, got shape {value.shape}")
                value = value.item()
            values[name] = float(value)
        now = time.time()
        self._csv.writerows((step, k, repr(v), f"{now:.3f}") for k, v in values.items())
        self._file.flush()
        if self.wandb is not None:  # one W&B row per call, indexed by our step
            self.wandb.experiment.log(values, step=step)
        if self.tensorboard is not None:
            for k, v in values.items():
                self.tensorboard.log_scalar(k, v, step=step)
        if self.config.console:
            shown = ", ".join(f"{k}={_fmt(v)}" for k, v in values.items())
            log.info("step %d: %s", step, shown)

    def log_video(self, name: str, path: str | Path, step: int) -> None:
        """Log the video file ``path`` (``.gif`` or ``.mp4``) under ``name`` at ``step``.

        W&B gets it as a ``wandb.Video`` (copied into the W&B run's media files, so offline runs
        sync it); the CSV and TensorBoard keep only scalars, and the file stays where it is.

        Raises:
            ValueError: a name outside the scheme.
        """
        check_metric_name(name)
        if self.wandb is not None:
            import wandb

            self.wandb.experiment.log({name: wandb.Video(str(path))}, step=step)
        if self.config.console:
            log.info("step %d: %s=%s", step, name, path)

    def set_summary(self, metrics: Mapping[str, float | int]) -> None:
        """Record final values in the W&B run summary (the CSV keeps the logged history).

        Integers stay integers (frames, updates); other values are stored as floats.

        Raises:
            ValueError: a name outside the scheme.
        """
        if self.wandb is not None:
            for k, v in metrics.items():
                value = v if isinstance(v, int) else float(v)
                self.wandb.experiment.summary[check_metric_name(k)] = value

    def close(self) -> None:
        """Flush and close every backend."""
        if not self._file.closed:
            self._file.close()
        if self.wandb is not None:
            self.wandb.experiment.finish()
            self.wandb = None
        if self.tensorboard is not None:
            self.tensorboard.experiment.close()
            self.tensorboard = None

    def __enter__(self) -> MetricLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _fmt(value: float) -> str:
    return f"{value:.4g}" if math.isfinite(value) else str(value)

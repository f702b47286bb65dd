"""The summary of a sweep: one row per grid point, seeds aggregated.

For each point, the seeds asked and done (a run is done when its ``job.yaml`` says so), and for
each final metric the mean and the 95% percentile-bootstrap interval over the seeds done
(:func:`marl_gn.analysis.stats.bootstrap_ci`). A final metric is the last logged value of an
``eval/*`` metric for ``train`` runs or of a ``predict/*`` metric for ``predict`` runs
(:data:`FINAL_PREFIX`); non-finite values are left out. For ``train`` runs the value of
``eval/<name>`` is that of the final evaluation, ``final/<name>``
(``control.eval.final_episodes`` episodes), where the run has one, else the last periodic
evaluation's. Written to the sweep folder as ``summary.csv`` (one column per grid key,
``seeds``, ``seeds_done``, ``seeds_missing``, then ``<metric>_mean``, ``<metric>_low``,
``<metric>_high``) and ``summary.md``.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from marl_gn.analysis.stats import Interval, bootstrap_ci
from marl_gn.config.yaml_files import read_yaml
from marl_gn.runs.metrics import FINAL_EVALUATION, read_metrics
from marl_gn.runs.run_dir import METRICS_FILE
from marl_gn.sweep.plan import JOB_FILE, SWEEP_FILE, SweepPlan, point_dirname

FINAL_PREFIX = {"train": "eval/", "predict": "predict/"}
"""Per command, the prefix of the metrics whose last logged value the summary aggregates."""
_FINAL_NOTE = {"train": " (from the final evaluation, `final/*`, where a run has one)"}
SUMMARY_CSV = "summary.csv"
"""The summary table in the sweep folder, one row per grid point."""
SUMMARY_MD = "summary.md"
"""The same table in Markdown, ``mean [low, high]`` per cell, then the runs not done."""


def job_status(run_dir: str | Path) -> str:
    """The status in a run folder's ``job.yaml``: ``running``, ``done``, ``failed`` or
    ``interrupted``; ``missing`` when there is none (the job never started, or was killed)."""
    path = Path(run_dir) / JOB_FILE
    if not path.is_file():
        return "missing"
    return str((read_yaml(path) or {}).get("status", "missing"))


def final_metrics(run_dir: str | Path, command: str) -> dict[str, float]:
    """The last logged value of each final metric of a run, finite values only.

    Args:
        run_dir (str or Path): The run folder (its ``metrics.csv``).
        command (str): ``train`` (``eval/*`` metrics, from the final evaluation ``final/*``
            where the run has it) or ``predict`` (``predict/*``).
    """
    if not (Path(run_dir) / METRICS_FILE).is_file():
        return {}
    prefix = FINAL_PREFIX[command]
    logged = read_metrics(run_dir)
    if command == "train":  # the final evaluation, on more episodes, stands for the last one
        final = {n: v for n, v in logged.items() if n.startswith(FINAL_EVALUATION)}
        logged.update({prefix + n.removeprefix(FINAL_EVALUATION): v for n, v in final.items()})
    return {
        name: series[-1][1]
        for name, series in logged.items()
        if name.startswith(prefix) and series and math.isfinite(series[-1][1])
    }


def load_plan(sweep_dir: str | Path) -> SweepPlan:
    """The :class:`~marl_gn.sweep.plan.SweepPlan` in a sweep folder's ``sweep.yaml``.

    Raises:
        FileNotFoundError: The folder holds no ``sweep.yaml``.
    """
    path = Path(sweep_dir) / SWEEP_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{sweep_dir} holds no {SWEEP_FILE}; is it a sweep folder?")
    return SweepPlan.from_dict(read_yaml(path))


@dataclass(frozen=True)
class PointSummary:
    """One grid point of a sweep.

    Args:
        point (tuple of str): Its overrides (``("control.actor_lr=0.01",)``).
        values (dict): ``{grid key: value}`` as override text.
        seeds (tuple of int): The seeds asked.
        done (tuple of int): The seeds whose run is done.
        missing (tuple of Path): Run folders of the seeds not done.
        metrics (dict): ``{metric: Interval(mean, low, high)}`` (floats) over the seeds done.
    """

    point: tuple[str, ...]
    values: dict[str, str]
    seeds: tuple[int, ...]
    done: tuple[int, ...]
    missing: tuple[Path, ...]
    metrics: dict[str, Interval]


@dataclass(frozen=True)
class SweepSummary:
    """The summary of a sweep folder: its plan and one :class:`PointSummary` per grid point."""

    sweep_dir: Path
    plan: SweepPlan
    rows: tuple[PointSummary, ...]

    @property
    def metric_names(self) -> list[str]:
        """Every final metric of any point, in the order the runs logged them."""
        return list(dict.fromkeys(m for row in self.rows for m in row.metrics))

    @property
    def missing(self) -> list[Path]:
        """Run folders whose job is not done (failed, interrupted, killed or still running)."""
        return [path for row in self.rows for path in row.missing]

    def csv_rows(self) -> list[dict[str, Any]]:
        """The rows of ``summary.csv``: grid values, seed counts, then mean/low/high per metric."""
        out = []
        for row in self.rows:
            line: dict[str, Any] = dict(row.values)
            line["seeds"] = len(row.seeds)
            line["seeds_done"] = len(row.done)
            line["seeds_missing"] = " ".join(str(s) for s in row.seeds if s not in row.done)
            for name in self.metric_names:
                ci = row.metrics.get(name)
                for part in ("mean", "low", "high"):
                    line[f"{name}_{part}"] = "" if ci is None else getattr(ci, part)
            out.append(line)
        return out

    def to_markdown(self) -> str:
        """``summary.md``: a table of ``mean [low, high]`` per point and metric, then the runs
        that are not done."""
        plan = self.plan
        keys = list(plan.grid)
        lines = [
            f"# Sweep of {plan.recipe} (marl-gn {plan.command})",
            "",
            f"{len(self.rows)} points x {len(plan.seeds)} seeds "
            f"({', '.join(map(str, plan.seeds))}), launcher {plan.launcher}. Each cell is the mean "
            f"and 95% bootstrap interval over the seeds done of the last logged value of the "
            f"`{FINAL_PREFIX[plan.command]}*` metric{_FINAL_NOTE.get(plan.command, '')}.",
            "",
            "| " + " | ".join([*keys, "seeds done", *self.metric_names]) + " |",
            "|" + " --- |" * (len(keys) + 1 + len(self.metric_names)),
        ]
        for row in self.rows:
            cells = [_md(row.values[k]) for k in keys] + [f"{len(row.done)}/{len(row.seeds)}"]
            for name in self.metric_names:
                ci = row.metrics.get(name)
                cells.append("" if ci is None else f"{ci.mean:.4g} [{ci.low:.4g}, {ci.high:.4g}]")
            lines.append("| " + " | ".join(cells) + " |")
        if self.missing:
            lines += ["", "Runs not done (failed, interrupted, killed or still running):", ""]
            for path in self.missing:
                rel = path.relative_to(self.sweep_dir).as_posix()
                lines.append(f"- `{rel}`: {job_status(path)}")
        return "\n".join(lines) + "\n"

    def write(self) -> tuple[Path, Path]:
        """Write ``summary.csv`` and ``summary.md`` into the sweep folder; returns their paths."""
        rows = self.csv_rows()
        csv_path = self.sweep_dir / SUMMARY_CSV
        with csv_path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["seeds"])
            writer.writeheader()
            writer.writerows(rows)
        md_path = self.sweep_dir / SUMMARY_MD
        md_path.write_text(self.to_markdown())
        return csv_path, md_path


def summarize_sweep(sweep_dir: str | Path, *, write: bool = True) -> SweepSummary:
    """Aggregate the runs of a sweep folder per grid point (and write the summary files).

    Args:
        sweep_dir (str or Path): A folder written by :func:`marl_gn.sweep.plan.run_sweep`.
        write (bool, default True): Write ``summary.csv`` and ``summary.md``.

    Raises:
        FileNotFoundError: The folder holds no ``sweep.yaml``.
    """
    sweep_dir = Path(sweep_dir)
    plan = load_plan(sweep_dir)
    rows = []
    for point in plan.points:
        done, missing, samples = [], [], {}
        for seed in plan.seeds:
            run_dir = sweep_dir / point_dirname(point, seed)
            if job_status(run_dir) != "done":
                missing.append(run_dir)
                continue
            done.append(seed)
            for name, value in final_metrics(run_dir, plan.command).items():
                samples.setdefault(name, []).append(value)
        metrics = {}
        for name, values in samples.items():
            ci = bootstrap_ci(values)
            metrics[name] = Interval(float(ci.mean), float(ci.low), float(ci.high))
        values = dict(zip(plan.grid, (o.partition("=")[2] for o in point), strict=True))
        rows.append(PointSummary(point, values, plan.seeds, tuple(done), tuple(missing), metrics))
    summary = SweepSummary(sweep_dir, plan, tuple(rows))
    if write:
        summary.write()
    return summary


def _md(text: str) -> str:
    return text.replace("|", "\\|")

"""W&B dashboards as code: the paper's figures as a saved workspace (and a report) of a project.

:func:`dashboard_spec` describes the dashboard as plain data, a :class:`Dashboard` of
:class:`Section` of :class:`Panel`, from the names the runs log (docs/metrics.md): the
normalized score and return against frames (paper Fig. 6), collisions and the other task
metrics, the training cost against N, and the prediction errors against the horizon (Fig. 7).
Runs are grouped as the runs table groups them (:data:`DEFAULT_GROUP_BY`: the W&B job type, which
is ``control.algorithm`` for ``marl-gn train`` and ``predict_<target>_<model>`` for ``marl-gn
predict``, then N), and every line and bar is the mean over the group's runs (its seeds) with a
band (:data:`BANDS`). :func:`build_workspace` and :func:`build_report` turn the description into
``wandb_workspaces`` objects (the optional ``dashboard`` extra, imported only there);
:func:`write_dashboard` writes it, with the workspace's W&B view specification, to a JSON file.

The metric names are spelled here; ``tests/analysis/test_dashboards.py`` checks each against what
a tiny training run and a tiny prediction run log.

Example:
    >>> spec = dashboard_spec("marl_gn")
    >>> [s.name for s in spec.sections]
    ['Score (Fig. 6)', 'Collisions and coverage', 'Training cost against N', 'Prediction (Fig. 7)']
    >>> spec.sections[0].panels[0].metrics[0], spec.group_by
    ('eval/normalized_score', ('JobType', 'env.num_agents'))
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from marl_gn.config import RecipeError, load_recipe
from marl_gn.errors import ResourceError

STEP = "Step"
"""W&B's x-axis of the step each metric was logged at: frames for ``marl-gn train``, iterations
for ``marl-gn predict``."""
RUN_ATTRIBUTES = ("JobType", "Group")
"""W&B run fields a dashboard can group by, besides dotted recipe keys (the W&B config is the
resolved recipe)."""
DEFAULT_GROUP_BY = ("JobType", "env.num_agents")
"""The algorithm (or the predictor), then N: the runs of a group are the seeds of one setting."""
BANDS = ("minmax", "stddev", "stderr")
"""The band around the mean over a group's runs: min to max, one standard deviation, one
standard error."""
PANEL_KINDS = ("line", "bar", "scatter")
INSTALL_HINT = "pip install 'marl-gn[dashboard]'"

REFERENCES = ("unclaimed_landmark", "nearest_landmark")
"""The scripted references whose normalized score evaluations log (simple_spread)."""
PROTOCOLS = ("recursive", "given_velocity", "one_step")
"""Rollout protocols of ``marl-gn predict`` (``marl_gn.prediction.rollout.PROTOCOLS``)."""
HORIZONS = (1, 5, 20, 100)
"""Horizons of the logged position errors (``marl_gn.prediction.rollout.HORIZONS``)."""
PREDICTION_BASELINES = ("constant_state", "constant_velocity", "exact_physics")
"""The baselines a state prediction run logs beside its model, ``predict/baseline/<name>/...``."""


@dataclass(frozen=True)
class Panel:
    """One chart of a dashboard.

    Attributes:
        kind (str): ``"line"``: the metrics' history against ``x``, per group the mean over its
            runs with a band; ``"bar"``: the metrics' last values (the W&B summary), per group
            the mean with a band; ``"scatter"``: one point per run, its last value of the single
            metric against the recipe key ``x``.
        title (str): The chart's title.
        metrics (tuple of str): Metric names (the y-axis).
        x (str, optional): Line: :data:`STEP` or a metric logged with the same step; scatter: a
            dotted recipe key; bar: None.
    """

    kind: str
    title: str
    metrics: tuple[str, ...]
    x: str | None = None

    def __post_init__(self):
        if self.kind not in PANEL_KINDS:
            raise ValueError(f"panel kind must be one of {PANEL_KINDS}, got {self.kind!r}")
        if self.kind == "scatter" and len(self.metrics) != 1:
            raise ValueError(f"a scatter panel plots one metric, got {self.metrics}")


@dataclass(frozen=True)
class Section:
    """A named group of panels (a workspace section, a report heading).

    Attributes:
        name (str): Its title.
        description (str): What it shows (the report's paragraph under the heading).
        panels (tuple of Panel): Its charts, in order.
    """

    name: str
    description: str
    panels: tuple[Panel, ...]


@dataclass(frozen=True)
class Dashboard:
    """A dashboard of one W&B project.

    Attributes:
        project (str): The W&B project (``logger.wandb.project``).
        entity (str or None): The W&B entity; None for the logged-in user's default.
        name (str): The workspace's (and report's) title.
        group_by (tuple of str): Runs-table grouping: :data:`RUN_ATTRIBUTES` or recipe keys.
        band (str): One of :data:`BANDS`.
        sections (tuple of Section): The content.
    """

    project: str
    entity: str | None
    name: str
    group_by: tuple[str, ...]
    band: str
    sections: tuple[Section, ...]

    def metrics(self) -> set[str]:
        """Every metric name the panels plot."""
        return {m for s in self.sections for p in s.panels for m in p.metrics}

    def to_dict(self) -> dict[str, Any]:
        """The dashboard as JSON-ready data (tuples as lists)."""
        return json.loads(json.dumps(asdict(self)))


def _line(title: str, *metrics: str, x: str = STEP) -> Panel:
    return Panel("line", title, metrics, x)


def _bar(title: str, *metrics: str) -> Panel:
    return Panel("bar", title, metrics)


def _against_n(title: str, metric: str) -> Panel:
    return Panel("scatter", title, (metric,), "env.num_agents")


def score_section() -> Section:
    """Paper Fig. 6: normalized score (with the scripted references) and return."""
    references = [f"eval/reference/{name}" for name in REFERENCES]
    return Section(
        "Score (Fig. 6)",
        "Normalized score (0: the random policy, 1: the greedy assignment; the scripted "
        "references as lines) and mean per-agent return of the deterministic policy, against "
        "frames and wall-clock seconds; the final evaluation's values per group.",
        (
            _line("normalized score against frames", "eval/normalized_score", *references),
            _line("return against frames", "eval/return"),
            _line("normalized score against seconds", "eval/normalized_score", x="time/elapsed_s"),
            _bar("final normalized score", "final/normalized_score"),
            _bar("final return", "final/return"),
            _against_n("final normalized score against N", "final/normalized_score"),
        ),
    )


def collision_section() -> Section:
    """Collisions per episode and the landmark metrics of Cooperative Navigation."""
    return Section(
        "Collisions and coverage",
        "Per evaluation episode: agent pairs in contact summed over the steps, the sum over "
        "landmarks of the nearest agent's distance, and the landmarks covered (mean over steps); "
        "the final evaluation's collisions per group.",
        (
            _line("collisions per episode against frames", "eval/collisions"),
            _line("landmark distance sum against frames", "eval/min_dist_sum"),
            _line("landmarks covered against frames", "eval/landmarks_covered"),
            _bar("final collisions per episode", "final/collisions"),
        ),
    )


def cost_section() -> Section:
    """Training cost: throughput and update time, per group and against N."""
    return Section(
        "Training cost against N",
        "Frames per second of the whole run (collection, updates, evaluation), seconds of the "
        "last batch's replay write and updates, and wall-clock seconds of the run: each run's "
        "last value against N, and per group.",
        (
            _against_n("frames per second against N", "time/fps"),
            _against_n("update seconds per batch against N", "time/update_s"),
            _bar("frames per second", "time/fps"),
            _bar("run seconds", "time/elapsed_s"),
            _line("frames per second against frames", "time/fps"),
        ),
    )


def prediction_section() -> Section:
    """Paper Fig. 7: position errors of ``marl-gn predict`` runs against the horizon."""
    horizons = ", ".join(map(str, HORIZONS))
    panels = [
        _bar(
            f"{protocol.replace('_', ' ')} position MSE at horizons {horizons}",
            *(f"predict/{protocol}_position_mse_h{h}" for h in HORIZONS),
        )
        for protocol in PROTOCOLS
    ]
    baselines = (
        f"predict/baseline/{b}/recursive_position_mse_h{HORIZONS[-1]}" for b in PREDICTION_BASELINES
    )
    panels.append(_bar("baselines: recursive position MSE at the longest horizon", *baselines))
    panels.append(_line("training loss against iterations", "predict/train_loss"))
    return Section(
        "Prediction (Fig. 7)",
        "State prediction runs: mean squared position error of the final evaluation's rollouts "
        "at each horizon (one bar per horizon, per group: the predictor and N), the baselines "
        "beside them, and the training loss.",
        tuple(panels),
    )


def paper_sections() -> tuple[Section, ...]:
    """The default content: score, collisions, training cost, prediction."""
    return (score_section(), collision_section(), cost_section(), prediction_section())


def check_group_key(key: str) -> str:
    """``key`` if the runs table can group by it: a :data:`RUN_ATTRIBUTES` field or a recipe key.

    Raises:
        RecipeError: Neither (names ``--group-by``).
    """
    from marl_gn.analysis.grouping import recipe_value  # imports torch: not for `--help`

    if key not in RUN_ATTRIBUTES:
        try:
            recipe_value(load_recipe({}), key)
        except RecipeError:
            raise RecipeError(
                f"cannot group by {key!r}: neither a W&B run field ({', '.join(RUN_ATTRIBUTES)}) "
                "nor a recipe key such as env.num_agents",
                source="--group-by",
            ) from None
    return key


def dashboard_spec(
    project: str,
    *,
    entity: str | None = None,
    group_by: Sequence[str] = DEFAULT_GROUP_BY,
    band: str = "minmax",
    name: str | None = None,
    sections: Sequence[Section] | None = None,
) -> Dashboard:
    """The dashboard of ``project``: the paper's figures over its runs.

    Args:
        project (str): The W&B project.
        entity (str, optional): The W&B entity (default: the logged-in user's).
        group_by (sequence of str, default :data:`DEFAULT_GROUP_BY`): Runs-table grouping.
        band (str, default ``"minmax"``): One of :data:`BANDS`.
        name (str, optional): The title (default ``"marl-gn: <project>"``).
        sections (sequence of Section, optional): The content (default :func:`paper_sections`).

    Raises:
        RecipeError: An empty project, an unknown group key or band.
    """
    if not project or "/" in project:
        raise RecipeError(f"a W&B project name, without '/', got {project!r}", source="PROJECT")
    if band not in BANDS:
        raise RecipeError(f"band must be one of {', '.join(BANDS)}, got {band!r}", source="--band")
    keys = tuple(check_group_key(k) for k in group_by)
    if not keys:
        raise RecipeError("needs at least one key", source="--group-by")
    return Dashboard(
        project=project,
        entity=entity,
        name=name or f"marl-gn: {project}",
        group_by=keys,
        band=band,
        sections=tuple(paper_sections() if sections is None else sections),
    )


def _import_workspaces():
    """``(wandb_workspaces.workspaces, wandb_workspaces.reports.v2)``, or a one-line error."""
    try:
        import wandb_workspaces.reports.v2 as wr
        import wandb_workspaces.workspaces as ws
    except ImportError:
        raise ResourceError(
            f"W&B dashboards need the optional package wandb-workspaces: {INSTALL_HINT}"
        ) from None
    return ws, wr


def _panel(panel: Panel, band: str, wr):
    """The ``wandb_workspaces`` panel of ``panel``; line and bar panels follow the runs table's
    grouping (a group is drawn as the mean of its runs with the band)."""
    grouped = {"groupby_aggfunc": "mean", "groupby_rangefunc": band}
    if panel.kind == "line":
        return wr.LinePlot(title=panel.title, x=panel.x, y=list(panel.metrics), **grouped)
    if panel.kind == "bar":
        return wr.BarPlot(
            title=panel.title, metrics=list(panel.metrics), orientation="v", **grouped
        )
    return wr.ScatterPlot(
        title=panel.title, x=wr.Config(panel.x), y=wr.SummaryMetric(panel.metrics[0])
    )


def build_workspace(spec: Dashboard, *, entity: str | None = None):
    """The saved-workspace object of ``spec`` (``workspace.save()`` stores it on W&B).

    Args:
        spec (Dashboard): The dashboard.
        entity (str, optional): Overrides ``spec.entity`` (an offline specification has ``""``).

    Returns:
        wandb_workspaces.workspaces.Workspace

    Raises:
        ResourceError: ``wandb-workspaces`` is not installed (names the extra).
    """
    ws, wr = _import_workspaces()
    groupby = [ws.Metric(k) if k in RUN_ATTRIBUTES else ws.Config(k) for k in spec.group_by]
    return ws.Workspace(
        entity=entity or spec.entity or "",
        project=spec.project,
        name=spec.name,
        sections=[
            ws.Section(
                name=s.name, is_open=True, panels=[_panel(p, spec.band, wr) for p in s.panels]
            )
            for s in spec.sections
        ],
        settings=ws.WorkspaceSettings(x_axis=STEP, max_runs=100),
        runset_settings=ws.RunsetSettings(groupby=groupby),
    )


def build_report(spec: Dashboard, *, entity: str):
    """A report of ``spec``: per section a heading, its description and a panel grid over the
    project's runs, grouped as the workspace (``report.save()`` stores it; building the grid's
    run set needs the W&B server).

    Args:
        spec (Dashboard): The dashboard.
        entity (str): The W&B entity that owns the project (a report needs one).

    Returns:
        wandb_workspaces.reports.v2.Report

    Raises:
        ResourceError: ``wandb-workspaces`` is not installed (names the extra).
    """
    _, wr = _import_workspaces()
    groupby = [k if k in RUN_ATTRIBUTES else f"config.{k}" for k in spec.group_by]
    blocks = [wr.P(f"Runs of {entity}/{spec.project}, grouped by {', '.join(spec.group_by)}.")]
    for s in spec.sections:
        blocks += [
            wr.H2(s.name),
            wr.P(s.description),
            wr.PanelGrid(
                runsets=[wr.Runset(entity=entity, project=spec.project, groupby=groupby)],
                panels=[_panel(p, spec.band, wr) for p in s.panels],
            ),
        ]
    return wr.Report(
        entity=entity, project=spec.project, title=spec.name, width="fluid", blocks=blocks
    )


def workspace_viewspec(workspace) -> dict[str, Any]:
    """The view W&B stores for ``workspace`` (JSON-ready), as ``workspace.save()`` sends it."""
    from marl_gn.compat import workspace_model  # torch-free import of this module kept

    return workspace_model(workspace).model_dump(by_alias=True, exclude_none=True, mode="json")


def write_dashboard(spec: Dashboard, path: str | Path, *, report: bool = False) -> Path:
    """Write ``spec`` to the JSON file ``path``: the dashboard's sections and panels, whether a
    report was asked for, and ``wandb_workspace``, the W&B view of its workspace
    (:func:`workspace_viewspec`).

    Raises:
        ResourceError: ``wandb-workspaces`` is not installed (names the extra).
    """
    data = {**spec.to_dict(), "report": report}
    data["wandb_workspace"] = workspace_viewspec(build_workspace(spec))
    path = Path(path)
    if not path.parent.exists():  # a file in the way is NotADirectoryError, not FileExistsError
        path.parent.mkdir(parents=True)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path

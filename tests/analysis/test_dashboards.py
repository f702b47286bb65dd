"""The W&B dashboard of a project against what ``marl-gn train`` and ``marl-gn predict`` log.

The names a dashboard plots are checked against the ``metrics.csv`` of a tiny training run (with a
final evaluation) and a tiny state-prediction run made here, so that a metric renamed in the
trainer or the predictor fails this test.
"""

import json
import re
import sys

import pytest

from commandline import TINY, overridden
from marl_gn.analysis import dashboards as db
from marl_gn.config import RecipeError, load_recipe, recipe_to_dict
from marl_gn.errors import ResourceError
from marl_gn.runs import read_metrics

PREDICT_TINY = [
    "env.max_steps=10",
    "predict.horizon=5",
    "predict.window=1",
    "predict.iterations=2",
    "predict.log_every=1",
    "predict.episodes_per_refresh=2",
    "predict.eval_episodes=2",
    "predict.eval_every=200",
    "predict.progress=false",
    "logger.console=false",
]
"""Two iterations of the GN state predictor on 10-step episodes, errors up to horizon 5."""


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    """The metric names a tiny training run and a tiny prediction run log, the training run's
    W&B config (its resolved recipe) and the prediction run's horizon."""
    from marl_gn.control.trainer import train
    from marl_gn.prediction.train import train_predictor

    root = tmp_path_factory.mktemp("runs")
    cfg = load_recipe("quickstart", overridden(TINY, ["control.eval.final_episodes=2"]))
    train(cfg, root / "train")
    predict_cfg = load_recipe("predict_state_gn", PREDICT_TINY)
    train_predictor(predict_cfg, root / "predict")
    return {
        "train": set(read_metrics(root / "train")),
        "predict": set(read_metrics(root / "predict")),
        "config": recipe_to_dict(cfg),
        "horizon": predict_cfg.predict.horizon,
    }


@pytest.fixture(scope="module")
def ws():
    return pytest.importorskip("wandb_workspaces.workspaces", reason="the dashboard extra")


def unlogged(spec, logged):
    """The plotted names that the runs do not log; a position error at a horizon beyond the
    tiny prediction run's counts as logged when the run logs the name at its own horizon."""
    missing = set()
    for section in spec.sections:
        kind = "predict" if section.name.startswith("Prediction") else "train"
        for metric in (m for p in section.panels for m in p.metrics):
            found = re.fullmatch(r"(predict/.*_h)(\d+)", metric)
            if found and int(found[2]) > logged["horizon"]:
                metric = f"{found[1]}{logged['horizon']}"
            if metric not in logged[kind]:
                missing.add(metric)
    return missing


def test_every_plotted_metric_is_one_the_runs_log(logged):
    spec = db.dashboard_spec("p")
    assert unlogged(spec, logged) == set()
    for name in ("eval/normalized_score", "final/normalized_score", "eval/collisions"):
        assert name in spec.metrics()
    assert {"time/fps", "time/update_s", "predict/recursive_position_mse_h100"} <= spec.metrics()
    typo = db.Section("typo", "", (db.Panel("line", "t", ("eval/collision",), db.STEP),))
    assert unlogged(db.dashboard_spec("p", sections=[typo]), logged) == {"eval/collision"}


def test_horizons_protocols_and_baselines_are_the_predictors():
    from marl_gn.prediction.evaluate import reference_models
    from marl_gn.prediction.rollout import HORIZONS, PROTOCOLS

    assert db.HORIZONS == HORIZONS
    assert set(db.PROTOCOLS) == set(PROTOCOLS)
    assert set(db.PREDICTION_BASELINES) == set(reference_models("torch"))


def test_against_n_panels_read_the_number_of_agents_from_the_wandb_config(logged):
    spec = db.dashboard_spec("p")
    scatter = [p for s in spec.sections for p in s.panels if p.kind == "scatter"]
    assert scatter and {p.x for p in scatter} == {"env.num_agents"}
    assert logged["config"]["env"]["num_agents"] == 3  # the run's W&B config is its recipe


@pytest.mark.parametrize("band", db.BANDS)
def test_the_workspace_groups_by_job_type_then_n_with_a_band_over_seeds(ws, band):
    view = db.workspace_viewspec(db.build_workspace(db.dashboard_spec("p", band=band)))
    section = view["spec"]["section"]
    assert section["runSets"][0]["grouping"] == [
        {"section": "run", "name": "jobType"},
        {"section": "config", "name": "env.value.num_agents"},  # nested config: env.num_agents
    ]
    panels = [p for s in section["panelBankConfig"]["sections"] for p in s["panels"]]
    for s in section["panelBankConfig"]["sections"]:
        assert s["localPanelSettings"]["useRunsTableGroupingInPanels"] is True
    kinds = {p["viewType"] for p in panels}
    assert kinds == {"Run History Line Plot", "Bar Chart", "Scatter Plot"}
    for p in panels:
        config = p["config"]
        if p["viewType"] == "Scatter Plot":
            assert config["xAxis"] == "config:env.value.num_agents"
            assert config["yAxis"].startswith("summary:")
        else:  # the table's groups, each the mean of its runs with the band; no panel grouping
            assert (config["groupAgg"], config["groupArea"]) == ("mean", band)
            assert "groupBy" not in config
    score = next(p for p in panels if p["config"]["chartTitle"].startswith("normalized score"))
    assert score["config"]["xAxis"] == "_step"  # the logged step: frames
    assert score["config"]["metrics"][0] == "eval/normalized_score"


def test_the_workspace_holds_the_specifications_sections_and_metrics(ws):
    spec = db.dashboard_spec("proj", entity="team", group_by=["Group"])
    workspace = db.build_workspace(spec)
    assert (workspace.entity, workspace.project, workspace.name) == ("team", "proj", spec.name)
    assert [s.name for s in workspace.sections] == [s.name for s in spec.sections]
    view = db.workspace_viewspec(workspace)["spec"]["section"]
    assert view["runSets"][0]["grouping"] == [{"section": "run", "name": "group"}]
    for ours, theirs in zip(spec.sections, view["panelBankConfig"]["sections"], strict=True):
        got = [p["config"].get("metrics") or [p["config"]["yAxis"]] for p in theirs["panels"]]
        want = [
            list(p.metrics) if p.kind != "scatter" else [f"summary:{p.metrics[0]}"]
            for p in ours.panels
        ]
        assert got == want


def test_a_report_has_a_heading_description_and_panel_grid_per_section(ws):
    import wandb_workspaces.reports.v2 as wr

    spec = db.dashboard_spec("proj")
    report = db.build_report(spec, entity="team")
    assert (report.entity, report.project, report.title) == ("team", "proj", spec.name)
    grids = [b for b in report.blocks if isinstance(b, wr.PanelGrid)]
    headings = [b.text for b in report.blocks if isinstance(b, wr.H2)]
    assert headings == [s.name for s in spec.sections]
    assert [len(g.panels) for g in grids] == [len(s.panels) for s in spec.sections]
    for grid in grids:
        (runset,) = grid.runsets
        assert (runset.entity, runset.project) == ("team", "proj")
        assert runset.groupby == ["JobType", "config.env.num_agents"]


def test_write_dashboard_writes_the_panels_and_the_wandb_view(ws, tmp_path):
    spec = db.dashboard_spec("proj", band="stddev")
    path = db.write_dashboard(spec, tmp_path / "sub" / "d.json", report=True)
    data = json.loads(path.read_text())
    assert data["report"] is True and data["entity"] is None
    assert {k: data[k] for k in spec.to_dict()} == spec.to_dict()
    assert data["wandb_workspace"]["project"] == "proj"
    assert data["sections"][3]["panels"][0]["metrics"][-1] == "predict/recursive_position_mse_h100"


@pytest.mark.parametrize(
    ("kwargs", "source"),
    [
        ({"group_by": ["env.num_agent"]}, "--group-by"),
        ({"group_by": []}, "--group-by"),
        ({"band": "iqr"}, "--band"),
    ],
)
def test_bad_settings_name_the_option(kwargs, source):
    with pytest.raises(RecipeError, match=f"^{source}: "):
        db.dashboard_spec("p", **kwargs)
    with pytest.raises(RecipeError, match="^PROJECT: "):
        db.dashboard_spec("entity/p")


def test_any_recipe_key_or_run_field_groups():
    spec = db.dashboard_spec("p", group_by=["Group", "control.algorithm", "predict.model.name"])
    assert spec.group_by == ("Group", "control.algorithm", "predict.model.name")


def test_without_the_extra_the_error_names_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "wandb_workspaces", None)  # import raises ImportError
    with pytest.raises(ResourceError, match=r"pip install 'marl-gn\[dashboard\]'"):
        db.build_workspace(db.dashboard_spec("p"))

"""benchmarks/tuning_study.py on a tiny study: runs are made once, their scores tabulated, their
data collected (the study of docs/results.md at its real size takes hours)."""

import json

import pytest

from commandline import TINY, benchmark_module, overridden


def _module():
    return benchmark_module("tuning_study")


def test_a_tiny_study_runs_once_tabulates_and_collects(tmp_path):
    ts = _module()
    tiny = overridden(TINY, ["control.eval.final_episodes=2"])
    study = ts.Study("spread_tuned", tiny, {"tuned": [], "paper": ts.PAPER}, seeds=(0,))
    first = ts.train_one(tmp_path, "tiny", study, "tuned", 0)
    assert "FAILED" not in first, (tmp_path / "tiny" / "tuned" / "seed0.log").read_text()
    assert ts.train_one(tmp_path, "tiny", study, "tuned", 0).startswith("done before")
    # a run made before the final evaluation existed: its later evaluation is read instead
    paper = ts.run_dir(tmp_path, "tiny", "paper", 0)
    paper.mkdir(parents=True)
    (paper / "metrics.csv").write_text(
        "step,metric,value,wall_time\n200,eval/normalized_score,0.25,0\n"
    )
    (paper / ts.FINAL_EVAL).write_text(json.dumps({"final/normalized_score": 0.5}))
    (paper / "DONE").touch()
    rows = ts.table(tmp_path, "tiny", study, (0,)).splitlines()
    tuned = ts.scores(ts.run_dir(tmp_path, "tiny", "tuned", 0))
    assert set(tuned) == {"final", "eval"}
    assert rows[2].startswith("| tuned |") and f"{tuned['final']:.2f} [" in rows[2]
    assert (
        rows[3].startswith("| paper |") and "| 0.50 [0.50, 0.50] | 0.25 [0.25, 0.25] |" in rows[3]
    )
    assert ts.collect(tmp_path, "tiny", tmp_path / "data") == 2
    kept = sorted(p.name for p in (tmp_path / "data" / "tiny" / "paper" / "seed0").iterdir())
    assert kept == ["final_eval.json", "metrics.csv"]
    # the collected data (no DONE markers) tabulate as the runs do
    assert ts.table(tmp_path / "data", "tiny", study, (0,)) == "\n".join(rows) + "\n"


def test_every_cell_of_every_study_is_a_recipe_that_trains():
    from marl_gn.config import check_control, load_recipe, merge_overrides

    ts = _module()
    for study in ts.STUDIES.values():
        for overrides in study.cells.values():
            cfg = load_recipe(study.recipe, merge_overrides(study.base, overrides, ts.COMMON))
            check_control(cfg)  # a cell that does not fit raises a RecipeError naming it


@pytest.mark.parametrize(
    ("recipe", "study"),
    [
        ("spread_n6", "n6_local_critic"),
        ("spread_n10", "n10_local_critic"),
        ("quickstart", "n3_quick"),
        ("spread_n30", "n30_long"),
    ],
)
def test_the_many_agent_recipes_are_the_studys_gn_maddpg_runs(recipe, study):
    import dataclasses

    from marl_gn.config import load_recipe, merge_overrides

    s = _module().STUDIES[study]
    shipped = load_recipe(recipe)
    cell = load_recipe(s.recipe, merge_overrides(s.base, s.cells["gn_maddpg"]))
    assert dataclasses.replace(shipped, name="x", summary="") == dataclasses.replace(
        cell, name="x", summary=""
    )

from datetime import datetime

import pytest

from marl_gn.config import load_recipe
from marl_gn.runs import create_run_dir, run_dir_for


def test_default_layout_is_root_name_timestamp(tmp_path):
    cfg = load_recipe({"name": "demo", "run": {"root": str(tmp_path)}})
    path = run_dir_for(cfg, now=datetime(2026, 1, 2, 3, 4, 5))
    assert path == tmp_path / "demo" / "20260102-030405"


def test_same_timestamp_gets_a_suffix(tmp_path):
    cfg = load_recipe({"name": "demo", "run": {"root": str(tmp_path)}})
    now = datetime(2026, 1, 2, 3, 4, 5)
    (tmp_path / "demo" / "20260102-030405").mkdir(parents=True)
    assert run_dir_for(cfg, now=now).name == "20260102-030405-1"


def test_create_writes_recipe_and_log_and_reloads_equal(tmp_path):
    cfg = load_recipe("quickstart", [f"run.dir={tmp_path / 'r'}", "seed=4"])
    path = create_run_dir(cfg)
    assert path == tmp_path / "r"
    assert load_recipe(path / "recipe.yaml") == cfg
    assert "run folder" in (path / "log.txt").read_text()
    with pytest.raises(FileExistsError, match="already holds a run"):
        create_run_dir(cfg)
    assert create_run_dir(cfg, resume=True) == path


def test_the_log_follows_sys_stderr_when_it_is_replaced(tmp_path, monkeypatch):
    import io
    import logging
    import sys

    from marl_gn.runs import setup_logging

    setup_logging(tmp_path / "log.txt")
    first, second = io.StringIO(), io.StringIO()
    monkeypatch.setattr(sys, "stderr", first)
    logging.getLogger("marl_gn").info("one")
    first.close()  # what a test runner or a progress bar does to the stream it lent
    monkeypatch.setattr(sys, "stderr", second)
    logging.getLogger("marl_gn").info("two")
    assert "two" in second.getvalue()
    assert "one" in (tmp_path / "log.txt").read_text()


def test_a_metrics_row_cut_by_a_kill_is_no_result(tmp_path):
    from marl_gn.runs.run_dir import run_has_results

    (tmp_path / "metrics.csv").write_bytes(b"step,metric,value,wall_time\r\n50,train/x,1.")
    assert not run_has_results(tmp_path)  # the run never started: its folder may be removed
    (tmp_path / "metrics.csv").write_bytes(b"step,metric,value,wall_time\r\n50,train/x,1.0,2\r\n")
    assert run_has_results(tmp_path)


def test_notes_go_at_the_top_of_the_recipe_after_its_comments_and_load_as_before(tmp_path):
    from marl_gn.runs.run_dir import NOTE_PREFIX, add_recipe_notes

    cfg = load_recipe("quickstart", [f"run.dir={tmp_path / 'r'}"])
    path = create_run_dir(cfg) / "recipe.yaml"
    path.write_text("# resumed at frame 200: seed: 0 -> 0\n" + path.read_text())
    add_recipe_notes(path, ["env.num_agents: trained with 6 agents", "x: y"])
    lines = path.read_text().splitlines()
    assert lines[:3] == [
        "# resumed at frame 200: seed: 0 -> 0",
        NOTE_PREFIX + "env.num_agents: trained with 6 agents",
        NOTE_PREFIX + "x: y",
    ]
    assert load_recipe(path) == cfg
    add_recipe_notes(tmp_path / "missing.yaml", ["x"])  # no recipe there: nothing to note
    assert not (tmp_path / "missing.yaml").exists()

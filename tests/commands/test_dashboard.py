"""``marl-gn dashboard``: without W&B credentials or server it writes the specification, says so
in one line and exits 0, without waiting on a network."""

import json
import sys

import pytest

from marl_gn.cli import main

pytest.importorskip("wandb_workspaces", reason="the dashboard extra")


@pytest.fixture
def no_credentials(tmp_path, monkeypatch):
    """No API key, an empty home (no netrc, no W&B settings), the working directory a tmp one."""
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("NETRC", str(tmp_path / "netrc"))
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.delenv("WANDB_MODE", raising=False)
    monkeypatch.delenv("WANDB_CONFIG_DIR", raising=False)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_without_credentials_it_writes_the_specification_in_one_line(no_credentials, capsys):
    assert main(["dashboard", "proj", "--report"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    (line,) = out.splitlines()
    assert line.startswith("W&B offline (no W&B credentials for ")
    assert "to dashboard.json" in line
    data = json.loads((no_credentials / "dashboard.json").read_text())
    assert (data["project"], data["entity"], data["report"]) == ("proj", None, True)
    assert data["group_by"] == ["JobType", "env.num_agents"]
    metrics = {m for s in data["sections"] for p in s["panels"] for m in p["metrics"]}
    assert {"eval/normalized_score", "final/normalized_score", "eval/collisions"} <= metrics
    assert data["wandb_workspace"]["spec"]["section"]["runSets"][0]["grouping"]


def test_wandb_mode_offline_wins_over_credentials(no_credentials, monkeypatch, capsys):
    monkeypatch.setenv("WANDB_API_KEY", "x" * 40)
    monkeypatch.setenv("WANDB_MODE", "offline")
    out_file = no_credentials / "sub" / "d.json"
    args = ["dashboard", "proj", "--entity", "team", "--out", str(out_file), "--band", "stddev"]
    assert main(args) == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert line.startswith("W&B offline (WANDB_MODE=offline)") and str(out_file) in line
    data = json.loads(out_file.read_text())
    assert (data["entity"], data["band"]) == ("team", "stddev")


def test_credentials_and_a_server_that_does_not_answer(no_credentials, monkeypatch, capsys):
    monkeypatch.setenv("WANDB_API_KEY", "x" * 40)
    monkeypatch.setenv("WANDB_BASE_URL", "http://127.0.0.1:9")  # a closed local port
    assert main(["dashboard", "proj", "--group-by", "JobType"]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert "http://127.0.0.1:9 does not answer within 3 s" in line
    assert json.loads((no_credentials / "dashboard.json").read_text())["group_by"] == ["JobType"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--group-by", "env.num_agent"], "--group-by: cannot group by 'env.num_agent'"),
        (["--out", "x.json/y.json"], "x.json/y.json: a part of the path is a file"),
        (["--out", "x.json/a/y.json"], "a part of the path is a file"),
    ],
)
def test_errors_are_one_line_with_exit_2(no_credentials, capsys, args, message):
    (no_credentials / "x.json").write_text("")
    assert main(["dashboard", "proj", *args]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and message in err


def test_without_the_extra_the_error_names_it(no_credentials, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "wandb_workspaces", None)  # import raises ImportError
    assert main(["dashboard", "proj"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'marl-gn[dashboard]'" in err
    assert not (no_credentials / "dashboard.json").exists()

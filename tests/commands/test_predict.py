"""``marl-gn predict``: every prediction recipe runs with tiny overrides."""

import os
from pathlib import Path

import pytest

from marl_gn.cli import main
from marl_gn.config import load_recipe, save_recipe
from marl_gn.graph.checkpoint import load_predictor

ROOT = Path(__file__).resolve().parents[2]
RECIPES = sorted(p.stem for p in (ROOT / "marl_gn" / "recipes").glob("predict_*.yaml"))
TINY = [
    "predict.iterations=3",
    "predict.eval_every=2",
    "predict.log_every=1",
    "predict.episodes_per_refresh=2",
    "predict.eval_episodes=2",
    "predict.horizon=5",
    "predict.window=2",
    "env.max_steps=6",
    "predict.progress=false",
    "logger.console=false",
]


def test_the_four_recipes_of_the_issue_exist():
    assert {
        "predict_state_gn",
        "predict_state_in",
        "predict_state_mlp",
        "predict_action_gn",
    } <= set(RECIPES)


@pytest.mark.parametrize("recipe", RECIPES)
def test_recipe_runs_with_tiny_overrides(tmp_path, recipe, capsys):
    run_dir = tmp_path / "run"
    assert main(["predict", recipe, *TINY, f"run.dir={run_dir}"]) == 0
    out = capsys.readouterr().out
    assert f"run folder: {run_dir}" in out
    cfg = load_recipe(run_dir / "recipe.yaml")
    assert cfg == load_recipe(recipe, [*TINY, f"run.dir={run_dir}"])
    _, info = load_predictor(run_dir / "predictor.pt")
    assert info["model_name"] == cfg.predict.model.name
    assert (run_dir / "metrics.csv").exists() and (run_dir / "log.txt").exists()
    if cfg.predict.target == "state":
        assert (run_dir / "errors.md").exists() and (run_dir / "rollout_x.png").exists()


def test_predict_with_wandb_offline_in_a_subprocess(tmp_path, marl_gn):
    run_dir = tmp_path / "run"
    out = marl_gn(
        "predict",
        "predict_state_in",
        *TINY,
        f"run.dir={run_dir}",
        "logger.backends=[wandb]",
        timeout=300,
        env={**os.environ, "HOME": str(tmp_path)},
    )
    assert out.returncode == 0, out.stderr
    from wandb_read import read_offline_run

    stored = read_offline_run(run_dir)
    logged = {k for row in stored.history for k in row}
    assert "predict/train_loss" in logged and "predict/recursive_position_mse_h5" in logged
    assert (stored.group, stored.job_type) == ("predict_state_in", "predict_state_in")
    assert sorted(stored.tags) == sorted(["simple_spread", "predict_state_in", "torch", "N=3"])
    assert stored.config["predict"]["model"]["name"] == "in"


def test_incompatible_settings_exit_2_before_any_work(tmp_path):
    run_dir = tmp_path / "run"
    code = main(["predict", "predict_state_gn", "env.max_steps=10", f"run.dir={run_dir}"])
    assert code == 2
    assert not run_dir.exists()


def test_an_action_and_a_state_predictor_load_as_the_control_embedding(tmp_path, tiny_overrides):
    import torch

    from marl_gn.modules import build_gn_model

    action_dir, state_dir = tmp_path / "action", tmp_path / "state"
    assert main(["predict", "predict_action_gn", *TINY, f"run.dir={action_dir}"]) == 0
    model = build_gn_model("frozen", checkpoint=action_dir / "predictor.pt")
    out, hidden = model(torch.zeros(5, 3, 4))
    assert out.shape == (5, 3, 5)  # the expert action it was trained to predict
    assert hidden.shape == (5, 3, 8) and not any(p.requires_grad for p in model.parameters())
    assert main(["predict", "predict_state_gn", *TINY, f"run.dir={state_dir}"]) == 0
    state_model = build_gn_model("frozen", checkpoint=state_dir / "predictor.pt")
    assert state_model.in_features == 9  # [node state, action]: an embedding on actions
    # ... and trains GN-MADDPG frozen end to end, E standardized
    run_dir = tmp_path / "control"
    args = [
        "train",
        "quickstart",
        *tiny_overrides,
        "control.embedding.mode=frozen",
        f"control.embedding.checkpoint={state_dir / 'predictor.pt'}",
        "control.embedding.normalize=checkpoint",  # with the statistics marl-gn predict stored
        f"run.dir={run_dir}",
        "--no-progress",
    ]
    assert main(args) == 0
    trained = torch.load(run_dir / "checkpoint.pt", weights_only=True)["algo"]
    for name, value in state_model.state_dict().items():
        assert torch.equal(trained[f"embedding.model.{name}"], value), name


def _checkpoint_iteration(run_dir):
    from marl_gn.prediction.checkpoint import CHECKPOINT_FILE, load_prediction_checkpoint

    assert not list(run_dir.glob(f".{CHECKPOINT_FILE}.*.tmp"))  # no torn write beside it
    return load_prediction_checkpoint(run_dir / CHECKPOINT_FILE)["counters"]["iteration"]


def test_ctrl_c_checkpoints_exits_130_and_resume_finishes_the_run(tmp_path, capsys):
    """Ctrl+C to a real process in its loop; the resume in this process."""
    import signal
    import subprocess
    import time

    from commandline import COMMAND, overridden
    from marl_gn.runs import read_metrics

    run_dir = tmp_path / "run"
    long = overridden(TINY, ["predict.iterations=1000000", "predict.checkpoint_every=1000000"])
    proc = subprocess.Popen(
        [*COMMAND, "predict", "predict_state_gn", *long, f"run.dir={run_dir}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    metrics, deadline = run_dir / "metrics.csv", time.time() + 120
    while time.time() < deadline and not (
        metrics.exists() and "predict/train_loss" in metrics.read_text()
    ):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert (
        err.strip().splitlines()[-1]
        == f"marl-gn: interrupted; continue with: marl-gn predict --resume {run_dir}"
    )
    done = _checkpoint_iteration(run_dir)
    assert 1 <= done < 1000000
    assert main(["predict", "--resume", str(run_dir), f"predict.iterations={done + 3}"]) == 0
    assert f"run folder: {run_dir}" in capsys.readouterr().out
    steps = [s for s, _ in read_metrics(run_dir)["predict/train_loss"]]
    assert steps == list(range(1, done + 4))  # logged every iteration: no gap, no duplicate
    recipe = (run_dir / "recipe.yaml").read_text()
    assert f"# resumed at iteration {done}: predict.iterations: 1000000 -> {done + 3}" in recipe
    assert _checkpoint_iteration(run_dir) == done + 3


@pytest.fixture
def finished(tmp_path):
    run_dir = tmp_path / "run"
    assert main(["predict", "predict_state_in", *TINY, f"run.dir={run_dir}"]) == 0
    return run_dir


def _one_line_error(err: str, *fragments: str) -> str:
    errors = [line for line in err.splitlines() if line.startswith("marl-gn: error: --resume: ")]
    assert len(errors) == 1 and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in errors[0], errors[0]
    return errors[0]


def test_resume_refuses_a_finished_run_a_changed_model_and_a_folder_without_checkpoint(
    finished, tmp_path, capsys
):
    from marl_gn.prediction.checkpoint import CHECKPOINT_FILE

    resume = ["predict", "--resume", str(finished)]
    assert main(resume) == 2
    _one_line_error(capsys.readouterr().err, f"{finished} is finished", "predict.iterations=6")
    assert main([*resume, "predict.model.hidden_size=16", "predict.iterations=6"]) == 2
    _one_line_error(capsys.readouterr().err, "cannot change predict.model.hidden_size (8 -> 16)")
    assert main([*resume, "predict.iterations=2"]) == 2
    _one_line_error(capsys.readouterr().err, "2 is below the 3 iterations")
    assert main(["predict", "--resume", str(tmp_path / "nothing")]) == 2
    _one_line_error(capsys.readouterr().err, "no checkpoint to resume", "no recipe.yaml")
    train_run = tmp_path / "train"
    train_run.mkdir()
    save_recipe(load_recipe("quickstart"), train_run / "recipe.yaml")
    assert main(["predict", "--resume", str(train_run)]) == 2
    _one_line_error(capsys.readouterr().err, "is a `marl-gn train` run", "marl-gn train --resume")
    (finished / CHECKPOINT_FILE).unlink()
    assert main(resume) == 2
    _one_line_error(capsys.readouterr().err, f"no checkpoint to resume in {finished}")


def test_a_finished_run_resumes_to_train_longer(finished, capsys):
    from marl_gn.runs import read_metrics

    assert main(["predict", "--resume", str(finished), "predict.iterations=5"]) == 0
    logged = read_metrics(finished)
    assert [s for s, _ in logged["predict/train_loss"]] == [1, 2, 3, 4, 5]
    assert [s for s, _ in logged["time/total_s"]] == [3, 5]  # each end, once


def test_the_command_names_the_checkpoint_file_of_the_library():
    from marl_gn.commands.predict import CHECKPOINT
    from marl_gn.prediction.checkpoint import CHECKPOINT_FILE

    assert CHECKPOINT == CHECKPOINT_FILE


def test_a_prediction_run_that_cannot_fit_in_memory_is_refused_before_its_folder(
    tmp_path, capsys, monkeypatch
):
    """``marl-gn predict`` with 100,000 agents: one line with the estimate, exit 2, no
    environment built and no run folder."""
    from marl_gn.cli import main
    from marl_gn.prediction import train as prediction_train

    def never(*args, **kwargs):
        raise AssertionError("prediction started")

    monkeypatch.setattr(prediction_train, "train_predictor", never)
    root = tmp_path / "runs"
    args = ["predict", "predict_state_gn", "env.num_agents=100000", f"run.root={root}"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("marl-gn: error: "), err
    assert "needs about" in err[0] and "available; lower" in err[0]
    assert not root.exists()

"""``marl-gn predict``: every prediction recipe runs with tiny overrides."""

import os
from pathlib import Path

import pytest

from marl_gn.cli import main
from marl_gn.config import load_recipe
from marl_gn.graph.checkpoint import load_predictor

ROOT = Path(__file__).resolve().parents[2]
RECIPES = sorted(p.stem for p in (ROOT / "recipes").glob("predict_*.yaml"))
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

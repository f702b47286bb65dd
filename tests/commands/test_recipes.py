"""Every shipped control recipe loads and trains with tiny overrides (its stages too)."""

import pytest
import torch
import yaml

from commandline import RECIPE_DIR, train_recipes

TRAIN_RECIPES = train_recipes()

CONTROL_RECIPES = [
    "quickstart",
    "quickstart_paper",
    "spread_tuned",
    "spread_mve",
    "ddpg_spread",
    "maddpg_spread",
    "matd3_spread",
    "gn_maddpg_spread",
    "gn_maddpg_pretrained_state",
    "gn_maddpg_pretrained_action",
    "maddpg_speaker_listener",
    "maddpg_tag",
    "maddpg_adversary",
    "maddpg_push",
]


def test_the_control_recipes_are_shipped():
    assert {p.stem for p in RECIPE_DIR.glob("*.yaml")} >= set(CONTROL_RECIPES)
    assert set(TRAIN_RECIPES) == set(CONTROL_RECIPES)  # a new one is trained below too


@pytest.mark.parametrize("recipe", TRAIN_RECIPES)
def test_recipe_trains_with_tiny_overrides(recipe, recipe_run):
    cfg, result, run_dir = recipe_run(recipe)
    assert (result.frames, result.updates) == (200, 3 * cfg.control.updates_per_batch)
    assert result.final_eval["eval/return"] == result.final_eval["eval/return"]  # not NaN
    assert result.final_episodes == 2 and "final/return" in result.final
    if cfg.env.task == "simple_spread":
        assert "eval/normalized_score" in result.final_eval
    assert (run_dir / "recipe.yaml").is_file() and (run_dir / "checkpoint.pt").is_file()


@pytest.mark.parametrize("recipe", ["gn_maddpg_pretrained_state", "gn_maddpg_pretrained_action"])
def test_a_pretrained_recipe_runs_its_stages_in_one_folder_and_notes_what_it_loaded(
    recipe, recipe_run
):
    from marl_gn.graph.checkpoint import load_predictor
    from marl_gn.runs import read_metrics

    _, _, run_dir = recipe_run(recipe)
    target = "state" if "state" in recipe else "action"
    for stage in ["pretrain"] + (["expert"] if target == "action" else []):
        assert yaml.safe_load((run_dir / stage / "stage.yaml").read_text())["status"] == "done"
    model, info = load_predictor(run_dir / "pretrain" / "predictor.pt")
    assert info["meta"]["target"] == target and model.in_features == (9 if target == "state" else 4)
    metrics = read_metrics(run_dir)
    assert any(name.startswith("train/pretrain/") for name in metrics)
    assert "eval/normalized_score" in metrics
    # the embedding stayed frozen: the control run's GN weights are the predictor's
    state = torch.load(run_dir / "checkpoint.pt", weights_only=True)["algo"]
    for name, value in model.state_dict().items():
        assert torch.equal(state[f"embedding.model.{name}"], value), name
    reads = "node_state_action" if target == "state" else "node_state"
    note = f"# note: control.embedding.inputs: {reads} (the prediction stage (predict_{target}_gn)"
    assert (run_dir / "recipe.yaml").read_text().startswith(note)

"""Every shipped control recipe loads and trains with tiny overrides (its stages too)."""

import pytest

from commandline import RECIPE_DIR, check_pretrained_run, train_recipes

TRAIN_RECIPES = train_recipes()

CONTROL_RECIPES = [
    "quickstart",
    "quickstart_paper",
    "spread_tuned",
    "spread_n6",
    "spread_n10",
    "spread_n30",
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
    _, _, run_dir = recipe_run(recipe)
    check_pretrained_run(run_dir, recipe)  # its stages done, the GN frozen at the predictor's
    target = "state" if "state" in recipe else "action"
    reads = "node_state_action" if target == "state" else "node_state"
    note = f"# note: control.embedding.inputs: {reads} (the prediction stage (predict_{target}_gn)"
    assert (run_dir / "recipe.yaml").read_text().startswith(note)

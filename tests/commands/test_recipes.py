"""Every shipped control recipe loads and trains with tiny overrides (its stages too)."""

import pytest

from commandline import RECIPE_DIR, check_pretrained_run, train_recipes

CURRICULUM_RECIPES = {  # recipe: (the recipe it trains at its own N, its stage's recipe)
    "spread_n6_curriculum": ("spread_n6", "quickstart"),
    "spread_n10_curriculum": ("spread_n10", "spread_n6_curriculum"),
    "spread_n30_curriculum": ("spread_n30", "spread_n10_curriculum"),
}
TRAIN_RECIPES = train_recipes()  # trained tiny

CONTROL_RECIPES = [
    "quickstart",
    "spread_paper",
    "spread_tuned",
    "spread_n6",
    "spread_n10",
    "spread_n30",
    "spread_mve",
    "spread_ddpg",
    "spread_maddpg",
    "spread_matd3",
    "spread_gn_maddpg",
    "spread_gn_maddpg_pretrained_state",
    "spread_gn_maddpg_pretrained_action",
    "speaker_listener_maddpg",
    "tag_maddpg",
    "adversary_maddpg",
    "push_maddpg",
]


def test_the_control_recipes_are_shipped():
    assert {p.stem for p in RECIPE_DIR.glob("*.yaml")} >= set(CONTROL_RECIPES)
    assert set(TRAIN_RECIPES) == set(CONTROL_RECIPES)  # a new one is trained below too
    assert set(train_recipes(curricula=True)) == set(CONTROL_RECIPES) | set(CURRICULUM_RECIPES)


@pytest.mark.parametrize("recipe", sorted(CURRICULUM_RECIPES))
def test_a_curriculum_recipe_is_its_n_s_recipe_started_from_the_chain_below(recipe, tmp_path):
    """Each link: the recipe at its own N with a shorter schedule, its stage the next recipe
    down (a tiny chain trains in tests/pipeline/test_stages.py)."""
    from dataclasses import asdict, replace

    from marl_gn.config import load_recipe
    from marl_gn.pipeline import stage_recipes

    own, below = CURRICULUM_RECIPES[recipe]
    cfg = load_recipe(recipe, command="train")
    stages = stage_recipes(cfg, tmp_path)
    assert stages.curriculum.name == below
    c = cfg.control
    assert c.total_frames < load_recipe(own, command="train").control.total_frames
    schedule = [
        f"control.total_frames={c.total_frames}",
        f"control.exploration.annealing_frames={c.exploration.annealing_frames}",
        f"control.eval.every_frames={c.eval.every_frames}",
        f"control.checkpoint.every_frames={c.checkpoint.every_frames}",
    ]
    same = load_recipe(own, schedule, command="train")
    ours = replace(cfg, name=own, summary=same.summary)
    ours = replace(ours, control=replace(c, curriculum=same.control.curriculum))
    assert asdict(ours) == asdict(same)  # the N's recipe, on the shorter schedule


@pytest.mark.parametrize("recipe", TRAIN_RECIPES)
def test_recipe_trains_with_tiny_overrides(recipe, recipe_run):
    cfg, result, run_dir = recipe_run(recipe)
    assert (result.frames, result.updates) == (200, 3 * cfg.control.updates_per_batch)
    assert result.final_eval["eval/return"] == result.final_eval["eval/return"]  # not NaN
    assert result.final_episodes == 2 and "final/return" in result.final
    if cfg.env.task == "simple_spread":
        assert "eval/normalized_score" in result.final_eval
    assert (run_dir / "recipe.yaml").is_file() and (run_dir / "checkpoint.pt").is_file()


@pytest.mark.parametrize(
    "recipe", ["spread_gn_maddpg_pretrained_state", "spread_gn_maddpg_pretrained_action"]
)
def test_a_pretrained_recipe_runs_its_stages_in_one_folder_and_notes_what_it_loaded(
    recipe, recipe_run
):
    _, _, run_dir = recipe_run(recipe)
    check_pretrained_run(run_dir, recipe)  # its stages done, the GN frozen at the predictor's
    target = "state" if "state" in recipe else "action"
    reads = "node_state_action" if target == "state" else "node_state"
    note = f"# note: control.embedding.inputs: {reads} (the prediction stage (predict_{target}_gn)"
    assert (run_dir / "recipe.yaml").read_text().startswith(note)

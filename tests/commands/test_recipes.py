"""Every shipped control recipe loads and trains with tiny overrides."""

from pathlib import Path

import pytest

from marl_gn.config import load_recipe
from marl_gn.control import train

RECIPE_DIR = Path(__file__).resolve().parents[2] / "recipes"
CONTROL_RECIPES = [
    "quickstart",
    "quickstart_paper",
    "spread_tuned",
    "ddpg_spread",
    "maddpg_spread",
    "matd3_spread",
    "gn_maddpg_spread",
    "maddpg_speaker_listener",
    "maddpg_tag",
    "maddpg_adversary",
    "maddpg_push",
]


def test_the_control_recipes_are_shipped():
    assert {p.stem for p in RECIPE_DIR.glob("*.yaml")} >= set(CONTROL_RECIPES)


@pytest.mark.parametrize("recipe", CONTROL_RECIPES)
def test_recipe_trains_with_tiny_overrides(recipe, tmp_path, tiny_overrides):
    cfg = load_recipe(recipe, tiny_overrides)
    result = train(cfg, tmp_path)
    assert (result.frames, result.updates) == (200, 3 * cfg.control.updates_per_batch)
    assert result.final_eval["eval/return"] == result.final_eval["eval/return"]  # not NaN
    if cfg.env.task == "simple_spread":
        assert "eval/normalized_score" in result.final_eval

from pathlib import Path

from marl_gn.config import RecipeConfig
from marl_gn.config.docs import render_recipe_docs, undocumented_fields

DOCS = Path(__file__).resolve().parents[2] / "docs" / "recipes.md"


def test_every_setting_has_a_docstring():
    assert undocumented_fields(RecipeConfig) == []


def test_recipes_md_is_generated_from_the_schema():
    assert DOCS.read_text() == render_recipe_docs(), "docs/recipes.md is stale: run `make docs`"


def test_reference_lists_every_key_with_its_doc():
    text = render_recipe_docs()
    assert "| `env.num_agents` | int or null (>= 1) | `null` |" in text
    assert "| `logger.wandb.mode` |" in text

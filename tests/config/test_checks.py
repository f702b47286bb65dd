"""Relation checks of a recipe: run by load_recipe, per command, naming the setting."""

import pytest

from marl_gn.config import (
    RecipeError,
    available_recipes,
    check_control,
    check_predict,
    check_recipe,
    load_recipe,
    recipe_command,
)

CONTROL = [
    (["control.frames_per_batch=30"], "control.frames_per_batch"),
    (["control.exploration.sigma_end=0.5"], "control.exploration.sigma_end"),
    (
        ["control.algorithm=gn_maddpg", "control.embedding.mode=frozen"],
        "control.embedding.checkpoint",
    ),
    (["control.replay.size=10", "control.batch_size=32"], "control.replay.size"),
    (
        ["control.embedding.mode=frozen", "control.embedding.aux_weight=0.1"],
        "control.embedding.aux_weight",
    ),
    (["control.embedding.normalize=checkpoint"], "control.embedding.normalize"),
    (["env.task=simple_tag", "control.policy_obs=local"], "control.policy_obs"),
    (
        ["control.policy_obs=local", "control.local_obs.landmarks=0", "control.local_obs.agents=0"],
        "control.local_obs",
    ),
    (["control.agent_id=true", "control.share_params=false"], "control.agent_id"),
    (["control.n_step=2", "control.gamma=0"], "control.n_step"),
    (["env.task=simple_tag", "control.policy_obs=entity"], "control.policy_obs"),
    (["env.task=simple_tag", "control.critic_obs=entity"], "control.critic_obs"),
    (
        ["control.critic_obs=entity", "control.entity.landmarks=0", "control.entity.agents=0"],
        "control.entity",
    ),
]


@pytest.mark.parametrize(("overrides", "key"), CONTROL)
def test_loading_refuses_control_settings_that_do_not_fit(overrides, key):
    with pytest.raises(RecipeError) as info:
        load_recipe({}, overrides, command="train")
    assert info.value.key == key and str(info.value).startswith("recipe: ")


def test_without_a_command_loading_checks_each_value_only():
    bad = load_recipe({}, ["control.frames_per_batch=30"])
    with pytest.raises(RecipeError, match="control.frames_per_batch"):
        check_control(bad)
    with pytest.raises(RecipeError, match="control.frames_per_batch"):
        load_recipe({}, ["control.frames_per_batch=30"], command="auto")


def test_each_command_applies_its_own_checks():
    # a valid control recipe is no valid prediction recipe on simple_tag, and the other way round
    tag = load_recipe("maddpg_tag")
    with pytest.raises(RecipeError) as info:
        check_predict(tag)
    assert info.value.key == "env.task"
    with pytest.raises(RecipeError) as info:
        load_recipe("maddpg_tag", command="predict")
    assert info.value.key == "env.task"
    # a prediction recipe whose episodes do not fit control batches still loads for predict
    predict = load_recipe("predict_state_gn", ["env.max_steps=120"], command="predict")
    assert recipe_command(predict) == "predict"
    with pytest.raises(RecipeError, match="control.frames_per_batch"):
        check_recipe(predict, "train")


def test_unknown_command():
    with pytest.raises(RecipeError, match=r"unknown command 'fly' \(allowed: train, predict\)"):
        check_recipe(load_recipe({}), "fly")


@pytest.mark.parametrize("name", available_recipes())
def test_every_shipped_recipe_loads_valid_for_its_command(name):
    cfg = load_recipe(name, command="auto")
    check_recipe(cfg, recipe_command(cfg))

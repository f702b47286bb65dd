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
    (["control.total_frames=150"], "control.total_frames"),  # a batch is 100 frames
    (["control.total_frames=50"], "control.total_frames"),  # less than one batch
    (["env.backend=vmas", f"control.eval.seed={2**32}"], "control.eval.seed"),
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
    (["env.task=simple_tag", "control.critic_obs=local"], "control.critic_obs"),
    (["env.task=simple_tag", "control.imitation.policy=greedy"], "control.imitation.policy"),
    (
        [
            "control.imitation.policy=greedy",
            "control.action=gumbel_softmax",
            "control.exploration.kind=none",
        ],
        "control.imitation.policy",
    ),
    (
        ["control.critic_obs=local", "control.local_obs.landmarks=0", "control.local_obs.agents=0"],
        "control.local_obs",
    ),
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
    tag = load_recipe("tag_maddpg")
    with pytest.raises(RecipeError) as info:
        check_predict(tag)
    assert info.value.key == "env.task"
    with pytest.raises(RecipeError) as info:
        load_recipe("tag_maddpg", command="predict")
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


def test_a_total_of_frames_that_is_not_whole_batches_is_refused_with_the_totals_that_are():
    """The run collects whole batches: 250 frames in batches of 100 would train 300, and 50
    would train 100, while recipe.yaml said otherwise."""
    with pytest.raises(RecipeError, match=r"would train 300 frames\), got 250; use 200 or 300$"):
        load_recipe({}, ["control.total_frames=250"], command="train")
    with pytest.raises(RecipeError, match=r"would train 100 frames\), got 50; use 100$"):
        load_recipe({}, ["control.total_frames=50"], command="train")
    assert load_recipe({}, ["control.total_frames=300"], command="train").control.total_frames


def test_seeds_are_bounded_where_torch_and_vmas_can_take_them():
    """``seed`` up to 2**31 - 1 (torch reads a seed's low 32 bits: 0 and 2**32 would train the
    same networks); with VMAS, which seeds NumPy, evaluation seeds below 2**32."""
    assert load_recipe({}, [f"seed={2**31 - 1}"]).seed == 2**31 - 1
    for seed in (2**31, 2**32, 2**64):
        with pytest.raises(RecipeError, match=rf"seed: invalid value {seed} \(allowed: >= 0, <="):
            load_recipe({}, [f"seed={seed}"])
    vmas = ["env.backend=vmas", "env.num_agents=3", "predict.horizon=25"]
    with pytest.raises(RecipeError, match="predict.eval_seed: must be below 2\\*\\*32"):
        load_recipe({}, [*vmas, f"predict.eval_seed={2**32}"], command="predict")
    load_recipe({}, [*vmas, f"control.eval.seed={2**32 - 1}"], command="train")
    load_recipe({}, [f"control.eval.seed={2**32}"], command="train")  # torch: no such bound

"""The tiny overrides that make any recipe train in seconds, and every shipped control recipe
trained tiny once per session, as fixtures."""

import pytest

from commandline import TINY, TINY_STAGES, overridden
from marl_gn.config import load_recipe


@pytest.fixture
def tiny_overrides():
    """Overrides that make any control recipe train 200 frames (3 updates) in seconds."""
    return list(TINY)


@pytest.fixture(scope="session")
def recipe_run(tmp_path_factory):
    """``recipe_run(name)``: the shipped control recipe ``name`` trained tiny (episodes of 5
    steps, its stages, and a final evaluation of 2 episodes) as ``marl-gn train`` trains it: its
    run folder and its ``recipe.yaml`` (not its learning-curve plot: drawing takes seconds).
    Each recipe is trained once per session; the tests only read its folder. Returns
    ``(cfg, result, run_dir)``."""
    from marl_gn.pipeline import check_training, train_recipe
    from marl_gn.runs import create_run_dir

    root, runs = tmp_path_factory.mktemp("recipe_runs"), {}

    def trained(name: str):
        if name not in runs:
            run_dir = root / name
            overrides = overridden(
                TINY,
                TINY_STAGES.get(name, []),
                ["env.max_steps=5", "control.eval.final_episodes=2", f"run.dir={run_dir}"],
            )
            cfg = load_recipe(name, overrides, command="train")
            check_training(cfg)
            create_run_dir(cfg)
            result = train_recipe(cfg, run_dir)
            runs[name] = (cfg, result, run_dir)
        return runs[name]

    return trained

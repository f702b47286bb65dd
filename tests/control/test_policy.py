"""Reading a training run back: the recipe as the run trained with it."""

from marl_gn.config import load_recipe
from marl_gn.config.loader import save_recipe
from marl_gn.control.policy import run_recipe
from marl_gn.runs.run_dir import PREDICTOR_FILE, PRETRAIN_DIR, RECIPE_FILE


def test_a_pretrained_run_reads_the_checkpoint_of_its_own_prediction_stage(tmp_path):
    # the pipeline trains with RUN_DIR/pretrain/predictor.pt, recipe.yaml keeps checkpoint: null
    save_recipe(
        load_recipe("spread_gn_maddpg_pretrained_state", command="train"), tmp_path / RECIPE_FILE
    )
    assert run_recipe(tmp_path).control.embedding.checkpoint is None  # no stage written yet
    stage = tmp_path / PRETRAIN_DIR / PREDICTOR_FILE
    stage.parent.mkdir()
    stage.write_bytes(b"")
    e = run_recipe(tmp_path).control.embedding
    assert e.checkpoint == str(stage) and e.mode == "frozen" and e.pretrain.recipe is None


def test_a_run_without_pretraining_reads_its_recipe_as_written(tmp_path):
    cfg = load_recipe("quickstart", ["seed=3"], command="train")
    save_recipe(cfg, tmp_path / RECIPE_FILE)
    (tmp_path / PRETRAIN_DIR).mkdir()
    (tmp_path / PRETRAIN_DIR / PREDICTOR_FILE).write_bytes(b"")  # a joint GN ignores it
    out = run_recipe(tmp_path)
    assert out.seed == 3 and out.control.embedding.checkpoint is None

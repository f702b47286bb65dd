"""The paper's pipeline in one run folder: expert, prediction, control; resume in any stage."""

import signal
import subprocess
import time

import pytest
import yaml

from commandline import COMMAND, TINY, check_pretrained_run, overridden
from marl_gn.config import load_recipe
from marl_gn.pipeline import EXPERT_DIR, PRETRAIN_DIR, STAGE_FILE, stage_recipes
from marl_gn.runs import read_metrics

TINY_CONTROL = [o for o in TINY if not o.startswith("control.log_every_frames")]
TINY_PREDICT = (
    "[predict.iterations=30,predict.eval_every=10,predict.eval_episodes=4,"
    "predict.episodes_per_refresh=4]"
)
TINY_EXPERT = "[control.algorithm=maddpg," + ",".join(TINY_CONTROL[:-1]) + "]"
STAGES = {
    "spread_gn_maddpg_pretrained_state": [f"control.embedding.pretrain.overrides={TINY_PREDICT}"],
    "spread_gn_maddpg_pretrained_action": [
        f"control.embedding.pretrain.overrides={TINY_PREDICT}",
        f"control.embedding.pretrain.expert_overrides={TINY_EXPERT}",
    ],
}


def test_stage_recipes_share_seed_task_and_n_and_chain_their_folders(tmp_path):
    world = ["env.task_kwargs.world_scale=2.0"]  # the world the node states come from
    cfg = load_recipe(
        "spread_gn_maddpg_pretrained_action",
        ["seed=7", "env.num_agents=4", *world],
        command="train",
    )
    stages = stage_recipes(cfg, tmp_path)
    for stage in (stages.expert, stages.pretrain):
        assert (stage.seed, stage.env.num_agents, stage.env.task) == (7, 4, "simple_spread")
        assert stage.env.task_kwargs == {"world_scale": 2.0}
    assert stages.expert.control.algorithm == "maddpg"
    assert stages.expert.run.dir == str(tmp_path / EXPERT_DIR)
    p = stages.pretrain.predict
    assert (p.target, p.policy, p.expert) == ("action", "checkpoint", str(tmp_path / EXPERT_DIR))
    emb = stages.control.control.embedding
    assert emb.checkpoint == str(tmp_path / PRETRAIN_DIR / "predictor.pt")
    assert emb.pretrain.recipe is None and emb.mode == "frozen"
    plain = load_recipe("quickstart", command="train")
    assert stage_recipes(plain, tmp_path).control is plain


@pytest.mark.parametrize(
    "recipe", ["spread_gn_maddpg_pretrained_action"]
)  # the state one: in-process
def test_a_pretrained_recipe_runs_from_marl_gn_train_alone(recipe, tmp_path, marl_gn):
    """Its three stages through the real command (tests/commands/test_recipes.py checks both
    pretrained recipes the same way in-process)."""
    run_dir = tmp_path / "run"
    out = marl_gn(
        "train", recipe, *TINY_CONTROL, *STAGES[recipe], f"run.dir={run_dir}", "--no-progress"
    )
    assert out.returncode == 0, out.stderr
    assert "normalized score" in out.stdout
    check_pretrained_run(run_dir, recipe)  # its stages done, the GN frozen at the predictor's


def test_an_auxiliary_state_loss_is_refused_for_an_action_predictor_before_any_stage(tmp_path):
    from marl_gn.config import RecipeError

    aux = ["control.embedding.mode=finetune", "control.embedding.aux_weight=0.1"]
    stage_recipes(load_recipe("spread_gn_maddpg_pretrained_state", aux, command="train"), tmp_path)
    cfg = load_recipe("spread_gn_maddpg_pretrained_action", aux, command="train")
    with pytest.raises(RecipeError, match="trains an action predictor") as info:
        stage_recipes(cfg, tmp_path)
    assert info.value.key == "control.embedding.aux_weight"
    assert not any(tmp_path.iterdir())


def test_resume_continues_in_the_stage_where_the_run_stopped(tmp_path, capsys):
    """Interrupted in the expert stage, then resumed: the expert continues from its checkpoint,
    the other stages run; a prediction stage that did not finish starts again. The run stopped
    is a real process (Ctrl+C); the resumes run in this process (``marl_gn.cli.main``)."""
    from marl_gn.cli import main

    run_dir = tmp_path / "run"
    long_expert = TINY_EXPERT.replace("control.total_frames=200", "control.total_frames=100000")
    args = [
        "train",
        "spread_gn_maddpg_pretrained_action",
        *TINY_CONTROL,
        f"control.embedding.pretrain.overrides={TINY_PREDICT}",
        f"control.embedding.pretrain.expert_overrides={long_expert}",
        f"run.dir={run_dir}",
        "--no-progress",
    ]
    proc = subprocess.Popen(
        [*COMMAND, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    expert_metrics = run_dir / EXPERT_DIR / "metrics.csv"
    deadline = time.time() + 120
    while time.time() < deadline and not (
        expert_metrics.exists() and "train/loss_value" in expert_metrics.read_text()
    ):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert (run_dir / EXPERT_DIR / "checkpoint.pt").is_file()
    assert not (run_dir / EXPERT_DIR / STAGE_FILE).exists()
    assert not (run_dir / PRETRAIN_DIR).exists()
    stopped_at = max(s for s, _ in read_metrics(run_dir / EXPERT_DIR)["train/loss_value"])

    short = f"control.embedding.pretrain.expert_overrides={TINY_EXPERT}"  # finish it soon
    resume = ["train", "--resume", str(run_dir), short, "--no-progress"]
    assert main(resume) == 0, capsys.readouterr().err
    steps = [s for s, _ in read_metrics(run_dir / EXPERT_DIR)["train/loss_value"]]
    assert steps == sorted(set(steps)) and steps[-1] >= stopped_at  # continued, no duplicates
    for stage in (EXPERT_DIR, PRETRAIN_DIR):
        assert yaml.safe_load((run_dir / stage / STAGE_FILE).read_text())["status"] == "done"
    assert "eval/normalized_score" in read_metrics(run_dir)

    # a prediction stage without its stage.yaml did not finish: resume trains it again
    (run_dir / PRETRAIN_DIR / STAGE_FILE).unlink()
    (run_dir / "checkpoint.pt").unlink()
    expert_mtime = (run_dir / EXPERT_DIR / "checkpoint.pt").stat().st_mtime
    assert main(resume) == 0, capsys.readouterr().err
    assert (run_dir / PRETRAIN_DIR / STAGE_FILE).is_file()
    assert (run_dir / EXPERT_DIR / "checkpoint.pt").stat().st_mtime == expert_mtime
    assert (run_dir / "checkpoint.pt").is_file()


@pytest.mark.parametrize(
    ("overrides", "key", "message"),
    [
        (
            ["control.embedding.pretrain.overrides=[predict.model.hidden_size=16]"],
            "control.embedding.hidden_size",
            "8, but the GN module of the prediction stage (predict_state_gn) has hidden_size 16",
        ),
        (
            ["control.embedding.pretrain.recipe=predict_state_in"],
            "control.embedding.pretrain.recipe",
            "predict_state_in trains a 'in' model; the embedding needs a 'gn' model",
        ),
        (
            ["control.embedding.pretrain.overrides=[predict.model.edge_features=true]"],
            "control.embedding.pretrain.recipe",
            "trains a GN module with edge features",
        ),
        (
            ["control.embedding.inputs=node_state"],
            "control.embedding.inputs",
            "node_state, but the prediction stage (predict_state_gn) is a state predictor",
        ),
        (
            [
                "control.embedding.pretrain.expert=spread_gn_maddpg_pretrained_state",
                "control.embedding.pretrain.expert_overrides=[]",
            ],
            "control.embedding.pretrain.expert",
            "spread_gn_maddpg_pretrained_state has stages of its own",
        ),
    ],
    ids=["hidden-size", "not-gn", "edge-features", "inputs", "nested-stages"],
)
def test_what_the_stages_cannot_honour_is_refused_before_any_stage_runs(
    tmp_path, overrides, key, message
):
    from marl_gn.config import RecipeError
    from marl_gn.pipeline import check_training, train_recipe

    recipe = (
        "spread_gn_maddpg_pretrained_action"
        if "expert" in overrides[0]
        else "spread_gn_maddpg_pretrained_state"
    )
    cfg = load_recipe(recipe, overrides, command="train")
    for check in (lambda: check_training(cfg), lambda: train_recipe(cfg, tmp_path)):
        with pytest.raises(RecipeError) as info:
            check()
        assert info.value.key == key and message in info.value.message
    assert not any(tmp_path.iterdir())  # no stage ran


def test_a_gn_maddpg_expert_is_a_stage_like_any_other_and_the_loaded_inputs_are_noted(tmp_path):
    """The expert's recipe decides its algorithm (expert_overrides that drop
    control.algorithm=maddpg train a gn_maddpg expert: its policy carries its hidden graph as
    the data's expert); with ``inputs: null`` the run notes what the loaded module reads."""
    from marl_gn.pipeline import check_training

    cfg = load_recipe(
        "spread_gn_maddpg_pretrained_action",
        ["control.embedding.pretrain.expert_overrides=[control.total_frames=200]"],
        command="train",
    )
    assert stage_recipes(cfg, tmp_path).expert.control.algorithm == "gn_maddpg"
    assert check_training(cfg, tmp_path) == [
        "control.embedding.inputs: node_state (the prediction stage (predict_action_gn) is an "
        "action predictor)"
    ]


def test_a_resume_with_nothing_left_to_do_is_refused_and_one_with_its_final_evaluation_left_runs_it(
    tmp_path,
):
    """Below the frames trained, or at them with the final evaluation done (or none asked), a
    resume is refused before anything is written; at them with the final evaluation still to
    run (a run stopped at its last batch, or one given final_episodes now) it runs just that."""
    from marl_gn.config import RecipeError
    from marl_gn.pipeline import check_training, train_recipe

    def tiny(*overrides):
        return load_recipe(
            "spread_maddpg", overridden(TINY, ["control.total_frames=100", *overrides])
        )

    train_recipe(tiny(), tmp_path)  # no final evaluation: final_episodes 0
    before = {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()}
    with pytest.raises(RecipeError, match=r"is below the 100 frames .* give at least 150"):
        train_recipe(tiny("control.total_frames=50"), tmp_path, resume=True)
    with pytest.raises(RecipeError, match=r"is finished \(100 of control.total_frames 100 frames"):
        check_training(tiny(), tmp_path, resume=True)
    assert {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()} == before
    result = train_recipe(tiny("control.eval.final_episodes=2"), tmp_path, resume=True)
    assert result.frames == 100 and result.final_episodes == 2 and "final/return" in result.final
    with pytest.raises(RecipeError, match="its final evaluation done"):
        check_training(tiny("control.eval.final_episodes=2"), tmp_path, resume=True)


def _chain(tmp_path):
    """Two tiny curriculum recipes: N = 2, then N = 3 from it (quickstart's local inputs)."""
    tiny = "\n".join(f"  - {o}" for o in TINY_CONTROL)
    first = tmp_path / "first.yaml"
    first.write_text("extends: quickstart\nenv: {num_agents: 2}\n")
    second = tmp_path / "second.yaml"
    second.write_text(
        "extends: quickstart\nenv: {num_agents: 3}\ncontrol:\n  curriculum:\n"
        f"    recipe: {first}\n    overrides:\n  {tiny.replace(chr(10), chr(10) + '  ')}\n"
    )
    return second


def test_a_curriculum_stage_gets_the_runs_seed_and_starts_the_run(tmp_path):
    from marl_gn.config import RecipeError
    from marl_gn.pipeline import CURRICULUM_DIR

    cfg = load_recipe("spread_n30_curriculum", ["seed=4", "threads=null"], command="train")
    stages = stage_recipes(cfg, tmp_path)
    stage = stages.curriculum
    assert (stage.seed, stage.threads, stage.env.num_agents) == (4, None, 10)
    assert stage.run.dir == str(tmp_path / CURRICULUM_DIR)
    assert stage.control.curriculum.recipe == "spread_n6_curriculum"  # its own, resolved later
    own = stages.control.control
    assert own.init_from == str(tmp_path / CURRICULUM_DIR) and own.curriculum.recipe is None
    assert stages.control.env.num_agents == 30
    clash = load_recipe("spread_n6_curriculum", ["control.init_from=elsewhere"], command="train")
    with pytest.raises(RecipeError, match="give one"):
        stage_recipes(clash, tmp_path)
    other = ["control.curriculum.recipe=tag_maddpg"]
    with pytest.raises(RecipeError, match="same task"):
        stage_recipes(load_recipe("quickstart", other, command="train"), tmp_path)


def test_a_curriculum_chain_trains_each_stage_in_one_folder_and_starts_from_the_last(tmp_path):
    from marl_gn.cli import main
    from marl_gn.pipeline import CURRICULUM_DIR

    second = _chain(tmp_path)
    run = tmp_path / "run"
    chain = [
        f"control.curriculum.recipe={second}",
        f"control.curriculum.overrides=[{','.join(TINY_CONTROL)}]",
    ]
    assert (
        main(
            [
                "train",
                "quickstart",
                *TINY_CONTROL,
                "env.num_agents=4",
                *chain,
                f"run.dir={run}",
                "--no-progress",
            ]
        )
        == 0
    )
    inner, innermost = run / CURRICULUM_DIR, run / CURRICULUM_DIR / CURRICULUM_DIR
    for folder, n in ((innermost, 2), (inner, 3), (run, 4)):
        assert yaml.safe_load((folder / "recipe.yaml").read_text())["env"]["num_agents"] == n
        assert read_metrics(folder)["eval/normalized_score"], folder
    assert (inner / STAGE_FILE).is_file() and (innermost / STAGE_FILE).is_file()
    log = (run / "log.txt").read_text()
    assert f"tensors from {inner}" in log  # the run started from the N = 3 stage
    assert f"tensors from {innermost}" in (inner / "log.txt").read_text()
    assert "control.init_from" not in (innermost / "log.txt").read_text()
    before = (innermost / "metrics.csv").read_text()
    resumed = ["train", "--resume", str(run), "control.total_frames=300", "--no-progress"]
    assert main(resumed) == 0  # the finished stages are skipped, the run continues
    assert (innermost / "metrics.csv").read_text() == before
    assert read_metrics(run)["eval/normalized_score"][-1][0] == 300

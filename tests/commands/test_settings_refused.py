"""Settings that cannot be honoured are refused in one line before any folder exists or any
stage runs; those honoured differently are recorded in the run's ``recipe.yaml`` (issue 25,
kind 3). Through the real ``marl-gn`` where the refusal comes before the learning layers are
imported, else through ``marl_gn.cli.main`` in this process (the same code, without the 5-15 s
of importing them in a new process)."""

from pathlib import Path

import pytest

from commandline import TINY, overridden
from marl_gn.cli import main


def one_line_error(returncode: int, err: str, *fragments: str) -> str:
    """Exit 2, no traceback, and one ``marl-gn: error:`` line holding every fragment."""
    assert returncode == 2, (returncode, err)
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("marl-gn: error:")]
    assert len(errors) == 1, err
    for fragment in fragments:
        assert fragment in errors[0], errors[0]
    return errors[0]


def nothing_in(root: Path) -> bool:
    """No run folder under ``root`` (it may not exist at all)."""
    return not root.exists() or not any(p.name == "recipe.yaml" for p in root.rglob("*"))


def predictor(path: Path, *, hidden_size: int = 8, **meta) -> Path:
    """An action predictor's GN checkpoint as ``marl-gn predict`` writes one (simple_spread,
    torch backend, 3 agents), ``meta`` entries replaced."""
    from marl_gn.graph import GNModule
    from marl_gn.graph.checkpoint import save_predictor

    kwargs = {"in_features": 4, "out_features": 5, "hidden_size": hidden_size}
    kwargs["hidden_features"] = hidden_size
    written = {"task": "simple_spread", "backend": "torch", "num_agents": 3, "target": "action"}
    model = GNModule(**kwargs)
    return save_predictor(path, model, model_name="gn", model_kwargs=kwargs, meta=written | meta)


def frozen(path: Path) -> list[str]:
    return ["control.embedding.mode=frozen", f"control.embedding.checkpoint={path}"]


def test_a_total_of_frames_that_is_not_whole_batches_is_refused(marl_gn, tmp_path, capsys):
    """frames_per_batch > total_frames collected twice the total while recipe.yaml said the
    total; a total between two batches collected the next batch's."""
    root = tmp_path / "runs"
    expected = "control.total_frames: must be a multiple of control.frames_per_batch = 50"
    args = overridden(TINY, ["control.total_frames=25"])
    out = marl_gn("train", "quickstart", *args, f"run.root={root}", "--no-progress")
    one_line_error(out.returncode, out.stderr, expected, "would train 50 frames), got 25; use 50")
    args = overridden(TINY, ["control.total_frames=225"])
    code = main(["train", "quickstart", *args, f"run.root={root}", "--no-progress"])
    one_line_error(code, capsys.readouterr().err, expected, "got 225; use 200 or 250")
    assert nothing_in(root)


def test_a_seed_torch_cannot_take_is_refused_by_show_and_train(marl_gn, tmp_path, capsys):
    """A seed beyond 2**63 was accepted by show and a traceback in train (torch.manual_seed)."""
    for seed in (2**31, 2**63 + 1, 2**64):
        out = marl_gn("show", "quickstart", f"seed={seed}")
        one_line_error(out.returncode, out.stderr, f"seed: invalid value {seed}", "<= 2147483647")
    root = tmp_path / "runs"
    code = main(["train", "quickstart", f"seed={2**64}", f"run.root={root}", "--no-progress"])
    one_line_error(code, capsys.readouterr().err, "seed: invalid value")
    assert nothing_in(root)
    assert marl_gn("show", "quickstart", f"seed={2**31 - 1}").returncode == 0


def test_a_recipe_with_a_key_given_twice_is_refused_before_any_folder(tmp_path, capsys):
    """PyYAML keeps the last of a key given twice: the first ``control`` block was dropped."""
    root = tmp_path / "runs"
    recipe = tmp_path / "twice.yaml"
    recipe.write_text("extends: quickstart\ncontrol:\n  actor_lr: 0.01\ncontrol:\n  tau: 0.1\n")
    expected = f"{recipe.resolve()}: duplicate key 'control' (lines 2 and 4); write each key once"
    for command in ("show", "train"):
        code = main([command, str(recipe), *TINY, f"run.root={root}"])
        one_line_error(code, capsys.readouterr().err, expected)
    assert nothing_in(root)


def test_a_whole_float_is_an_int_and_a_fraction_is_refused_before_any_folder(tmp_path, capsys):
    assert main(["show", "quickstart", "control.total_frames=1e5"]) == 0
    assert "  total_frames: 100000\n" in capsys.readouterr().out
    root = tmp_path / "runs"
    args = overridden(TINY, ["control.total_frames=200.5"])
    code = main(["train", "quickstart", *args, f"run.root={root}", "--no-progress"])
    one_line_error(code, capsys.readouterr().err, "got 200.5 (float); write 200 or 201")
    assert nothing_in(root)


@pytest.mark.parametrize(
    ("written", "overrides", "fragments"),
    [
        (
            {"hidden_size": 16},
            [],
            [
                "control.embedding.hidden_size: 8, but the GN module of",
                "has hidden_size 16",
                "set control.embedding.hidden_size=16",
            ],
        ),
        ({"task": "simple_tag"}, [], ["predicts simple_tag, and this run's env.task is"]),
        ({"backend": "vmas"}, [], ["was trained on the vmas backend"]),
        (
            {},
            ["control.embedding.inputs=node_state_action"],
            ["control.embedding.inputs: node_state_action, but", "is an action predictor"],
        ),
    ],
    ids=["hidden-size", "task", "backend", "target"],
)
def test_a_predictor_that_cannot_be_the_embedding_is_refused_before_any_folder(
    tmp_path, capsys, written, overrides, fragments
):
    """The checkpoint's size was used while recipe.yaml recorded the recipe's, and a predictor
    of another task, backend or target loaded without a word."""
    path = predictor(tmp_path / "p.pt", **written)
    root = tmp_path / "runs"
    args = ["train", "quickstart", *TINY, *frozen(path), *overrides, f"run.root={root}"]
    code = main([*args, "--no-progress"])
    one_line_error(code, capsys.readouterr().err, str(path), *fragments)
    assert nothing_in(root)


def test_a_predictor_of_another_n_trains_and_the_run_notes_it_in_recipe_yaml(tmp_path, capsys):
    path = predictor(tmp_path / "six.pt", num_agents=6)
    run_dir = tmp_path / "run"
    args = overridden(TINY, ["control.total_frames=100"])
    assert main(["train", "quickstart", *args, *frozen(path), f"run.dir={run_dir}"]) == 0
    recipe = (run_dir / "recipe.yaml").read_text().splitlines()
    assert recipe[:2] == [
        f"# note: control.embedding.inputs: node_state ({path} is an action predictor)",
        f"# note: env.num_agents: {path} was trained with 6 agents, this run has 3 (the GN "
        "module is size-agnostic)",
    ]
    capsys.readouterr()
    resumed = ["train", "--resume", str(run_dir), "control.total_frames=150", "--no-progress"]
    assert main(resumed) == 0, capsys.readouterr().err
    kept = (run_dir / "recipe.yaml").read_text().splitlines()
    assert kept[:3] == [*recipe[:2], "# resumed at frame 100: control.total_frames: 100 -> 150"]


@pytest.mark.parametrize(
    ("recipe", "overrides", "fragments"),
    [
        (
            "spread_gn_maddpg_pretrained_state",
            ["control.embedding.pretrain.overrides=[predict.model.hidden_size=16]"],
            [
                "control.embedding.hidden_size: 8, but the GN module of the prediction stage "
                "(predict_state_gn) has hidden_size 16"
            ],
        ),
        (
            "spread_gn_maddpg_pretrained_state",
            ["control.embedding.pretrain.recipe=predict_state_mlp"],
            ["predict_state_mlp trains a 'mlp' model; the embedding needs a 'gn' model"],
        ),
        (
            "spread_gn_maddpg_pretrained_action",
            [
                "control.embedding.pretrain.expert=spread_gn_maddpg_pretrained_state",
                "control.embedding.pretrain.expert_overrides=[]",
            ],
            [
                "control.embedding.pretrain.expert: spread_gn_maddpg_pretrained_state has stages "
                "of its own"
            ],
        ),
    ],
    ids=["stage-hidden-size", "stage-not-gn", "expert-with-stages"],
)
def test_a_stage_that_cannot_serve_is_refused_before_any_stage_runs(
    tmp_path, capsys, recipe, overrides, fragments
):
    """The expert stage used to train to its end before the prediction stage failed with a
    traceback; what a stage cannot give is refused first."""
    root = tmp_path / "runs"
    code = main(["train", recipe, *TINY, *overrides, f"run.root={root}", "--no-progress"])
    one_line_error(code, capsys.readouterr().err, *fragments)
    assert nothing_in(root)


def _files(run_dir: Path) -> dict[str, int]:
    return {str(p.relative_to(run_dir)): p.stat().st_mtime_ns for p in run_dir.rglob("*")}


def test_a_resume_with_nothing_to_train_says_so_and_writes_nothing(recipe_run, capsys):
    """--resume of a finished run never said it was finished, and a total below the frames done
    was accepted without a word (and without a final evaluation)."""
    _, result, run_dir = recipe_run("spread_maddpg")
    before, _ = _files(run_dir), capsys.readouterr()
    code = main(["train", "--resume", str(run_dir), "--no-progress"])
    done = f"{run_dir} is finished ({result.frames} of control.total_frames {result.frames} frames"
    one_line_error(code, capsys.readouterr().err, done, "control.total_frames=250")
    code = main(["train", "--resume", str(run_dir), "control.total_frames=100"])
    below = f"--resume: control.total_frames: 100 is below the {result.frames} frames {run_dir}"
    one_line_error(code, capsys.readouterr().err, below, "give at least 250")
    code = main(["train", "--resume", str(run_dir), "control.total_frames=220"])
    one_line_error(code, capsys.readouterr().err, "use 200 or 250")
    assert _files(run_dir) == before

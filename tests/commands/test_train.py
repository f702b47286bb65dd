"""``marl-gn train`` and ``marl-gn evaluate`` as a user runs them."""

import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch

from commandline import COMMAND, overridden
from marl_gn.config import RecipeError, load_recipe
from marl_gn.control import CHECKPOINT_FILE, load_checkpoint, train
from marl_gn.control.policy import load_learner
from marl_gn.runs import read_metrics

ROOT = Path(__file__).resolve().parents[2]


def test_train_then_evaluate_with_k_episodes(marl_gn, tiny_overrides, tmp_path, capsys):
    """The real ``marl-gn train``, then its run evaluated in this process (the command's code)."""
    from marl_gn.cli import main

    run_dir = tmp_path / "run"
    overrides = overridden(tiny_overrides, ["control.eval.final_episodes=3"])
    out = marl_gn("train", "quickstart", *overrides, f"run.dir={run_dir}", "--no-progress")
    assert out.returncode == 0, out.stderr
    assert "final evaluation (3 episodes): return" in out.stdout
    assert f"metrics: {run_dir / 'metrics.csv'}" in out.stdout
    assert f"plot:    {run_dir / 'learning_curve.png'}" in out.stdout
    assert "normalized score" in out.stdout
    assert (run_dir / "learning_curve.png").stat().st_size > 0
    assert [s for s, _ in read_metrics(run_dir)["eval/return"]] == [100, 200]
    code = main(["evaluate", str(run_dir), "--episodes", "3", "--num-agents", "3"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "agents: 3" in out and "episodes: 3" in out
    assert "eval/normalized_score:" in out


@pytest.mark.parametrize(
    ("recipe", "message"),
    [("spread_maddpg", "has parameters per agent"), ("spread_paper", "the policy reads o_i")],
)
def test_evaluate_at_another_n_says_why_it_cannot(tiny_overrides, tmp_path, recipe, message):
    cfg = load_recipe(recipe, overridden(tiny_overrides, ["control.total_frames=100"]))
    train(cfg, tmp_path)
    state = load_checkpoint(tmp_path / CHECKPOINT_FILE)
    assert load_learner(cfg, state, num_agents=3) is not None
    with pytest.raises(RecipeError, match=message):
        load_learner(cfg, state, num_agents=4)


def test_evaluate_at_another_n_refuses_a_policy_with_agent_ids(tiny_overrides):
    ids = ["control.policy_obs=local", "control.share_params=true", "control.agent_id=true"]
    cfg = load_recipe("quickstart", [*tiny_overrides, *ids])
    with pytest.raises(RecipeError, match="one-hot id .* cannot run at 4 agents") as err:
        load_learner(cfg, {}, num_agents=4)  # refused before the checkpoint is read
    assert err.value.source == "--num-agents"


@pytest.mark.parametrize("algorithm", ["gn_maddpg", "ddpg"])
def test_a_policy_on_the_local_observation_evaluates_at_any_n(
    tiny_overrides, tmp_path, capsys, algorithm
):
    """Trained and evaluated in this process (``marl_gn.cli.main``, the command's code)."""
    from marl_gn.cli import main

    run_dir = tmp_path / "run"
    overrides = [*tiny_overrides, f"control.algorithm={algorithm}", "control.policy_obs=local"]
    args = ["train", "quickstart", *overrides, f"run.dir={run_dir}", "--no-progress"]
    assert main(args) == 0, capsys.readouterr().err
    cfg = load_recipe(run_dir / "recipe.yaml")
    state = load_checkpoint(run_dir / CHECKPOINT_FILE)
    trained = load_learner(cfg, state)
    for n in (2, 6):
        algo = load_learner(cfg, state, num_agents=n)
        # the very same trained weights, whatever N
        for name, value in algo.actors.state_dict().items():
            assert torch.equal(value, trained.actors.state_dict()[name])
    capsys.readouterr()
    code = main(["evaluate", str(run_dir), "--episodes", "2", "--num-agents", "5"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "agents: 5" in out and "eval/normalized_score:" in out


def test_a_knn_embedding_runs_at_fewer_agents_than_k_as_the_full_graph(tiny_overrides, tmp_path):
    knn = ["control.policy_obs=local", "control.embedding.graph=knn", "control.embedding.k=3"]
    cfg = load_recipe("quickstart", [*tiny_overrides, "env.num_agents=4", *knn])
    train(cfg, tmp_path)
    state = load_checkpoint(tmp_path / CHECKPOINT_FILE)
    assert load_learner(cfg, state, num_agents=6).embedding.k == 3
    small = load_learner(cfg, state, num_agents=3)
    # every other agent: the full graph (tests/modules/test_embedding.py: the same embedding)
    assert small.embedding.graph == "knn" and small.embedding.k == 2
    for name, value in small.embedding.state_dict().items():
        assert torch.equal(value, state["algo"][f"embedding.{name}"])


def test_local_observation_is_refused_where_it_is_not_defined(tiny_overrides):
    from marl_gn.config import check_control

    cfg = load_recipe("tag_maddpg", [*tiny_overrides, "control.policy_obs=local"])
    with pytest.raises(RecipeError, match="control.policy_obs"):
        check_control(cfg)


def test_ctrl_c_checkpoints_exits_130_and_resume_finishes_the_run(tiny_overrides, tmp_path, capsys):
    """Ctrl+C to a real process; the resume in this process (``marl_gn.cli.main``)."""
    from marl_gn.cli import main

    run_dir = tmp_path / "run"
    args = [
        "train",
        "spread_maddpg",
        *overridden(
            tiny_overrides,
            ["control.total_frames=100000", "control.checkpoint.every_frames=100000"],
        ),
        f"run.dir={run_dir}",
        "--no-progress",
    ]
    proc = subprocess.Popen(
        [*COMMAND, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    metrics = run_dir / "metrics.csv"
    deadline = time.time() + 120
    while time.time() < deadline and not (
        metrics.exists() and "train/loss_value" in metrics.read_text()
    ):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert f"marl-gn train --resume {run_dir}" in err
    frames = load_checkpoint(run_dir / CHECKPOINT_FILE)["counters"]["frames"]
    assert 100 <= frames < 100000
    resume = ["train", "--resume", str(run_dir), f"control.total_frames={frames + 100}"]
    assert main([*resume, "--no-progress"]) == 0, capsys.readouterr().err
    steps = [s for s, _ in read_metrics(run_dir)["train/loss_value"]]
    assert steps == sorted(set(steps)) and steps[-1] == frames + 100  # no gaps, no duplicates


def test_bad_settings_are_one_line_errors_naming_the_key(tmp_path, capsys):
    from marl_gn.cli import main

    assert main(["train", "quickstart", "control.algorithm=iddpg"]) == 2
    assert "control.algorithm: invalid value 'iddpg'" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path / "nothing")]) == 2
    assert "no checkpoint to resume" in capsys.readouterr().err


def test_settings_that_do_not_fit_stop_before_the_run_folder_exists(tmp_path, capsys):
    from marl_gn.cli import main

    run_dir = tmp_path / "run"
    assert main(["train", "quickstart", "control.frames_per_batch=30", f"run.dir={run_dir}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "control.frames_per_batch: must be a multiple of" in err[0]
    assert not run_dir.exists()


def test_a_run_that_cannot_fit_in_memory_is_refused_before_anything_is_built(
    tmp_path, capsys, monkeypatch
):
    """``env.num_agents=100000``: one line with the estimate, the memory available and the
    settings to lower, exit 2, no environment built and no run folder."""
    from marl_gn.cli import main
    from marl_gn.control import builders

    def never(*args, **kwargs):
        raise AssertionError("an environment was built")

    monkeypatch.setattr(builders, "make_env", never)
    root = tmp_path / "runs"
    assert main(["train", "quickstart", "env.num_agents=100000", f"run.root={root}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("marl-gn: error: control.replay.size: training needs about ")
    assert "100000 agents" in err[0] and "GiB available; lower control.replay.size" in err[0]
    assert "env.num_agents" in err[0].split("; lower ")[1]
    assert not root.exists()


def test_a_resumed_run_that_cannot_fit_leaves_its_folder_as_it_was(
    tiny_overrides, tmp_path, capsys, monkeypatch
):
    """The memory check of ``--resume``; then the run's evaluation in chunks, with progress."""
    from marl_gn.cli import main
    from marl_gn.control import evaluation, memory

    run_dir = tmp_path / "run"
    args = ["train", "quickstart", *tiny_overrides, f"run.dir={run_dir}", "--no-progress"]
    assert main(args) == 0, capsys.readouterr().err
    before = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file() and p.name != ".lock"}
    monkeypatch.setattr(memory, "available_memory", lambda device: 2**20)  # 1 MiB
    resume = ["train", "--resume", str(run_dir), "control.total_frames=400", "--no-progress"]
    capsys.readouterr()
    assert main(resume) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "training needs about" in err[0], err
    assert "and cpu has 1.0 MiB available; lower" in err[0]
    after = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file() and p.name != ".lock"}
    assert after == before  # nothing lost, nothing half written

    monkeypatch.setattr(memory, "available_memory", lambda device: None)
    monkeypatch.setattr(evaluation, "EVAL_CHUNK", 2)
    assert main(["evaluate", str(run_dir), "--episodes", "5"]) == 0
    out, err = capsys.readouterr()
    assert "episodes: 5" in out and "eval/normalized_score:" in out
    assert "reference random" in err and "evaluate" in err  # 3 chunks: a progress bar
    assert main(["evaluate", str(run_dir), "--episodes", "5", "--no-progress"]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("has_checkpoint", [True, False])
def test_a_non_finite_loss_says_which_checkpoint_is_left(
    tiny_overrides, tmp_path, monkeypatch, capsys, has_checkpoint
):
    import argparse

    import marl_gn.control
    from marl_gn.commands import train as train_command
    from marl_gn.control import NonFiniteLossError

    def diverge(cfg, run_dir, **kwargs):
        if has_checkpoint:
            (run_dir / CHECKPOINT_FILE).write_bytes(b"")
        raise NonFiniteLossError("non-finite loss: train/loss_value=inf")

    monkeypatch.setattr(marl_gn.control, "train", diverge)
    args = argparse.Namespace(
        recipe="quickstart",
        overrides=[*tiny_overrides, f"run.dir={tmp_path / 'run'}"],
        resume=None,
        no_progress=True,
    )
    assert train_command.run(args) == train_command.EXIT_FAILED
    err = capsys.readouterr().err
    assert "train/loss_value=inf" in err
    if has_checkpoint:
        assert f"the last good checkpoint is {tmp_path / 'run' / CHECKPOINT_FILE}" in err
    else:
        assert "no checkpoint was written before it" in err


def test_a_run_folder_in_use_is_refused_and_free_again_when_its_process_ends(
    tiny_overrides, tmp_path, capsys
):
    """The run trains in a process of its own (it holds the lock); the commands that meet its
    folder run in this process (``marl_gn.cli.main``, the command's code without its imports)."""
    from marl_gn.cli import main

    run_dir = tmp_path / "run"
    args = [
        "train",
        "spread_maddpg",
        *overridden(
            tiny_overrides,
            ["control.total_frames=100000", "control.checkpoint.every_frames=100"],
        ),
        f"run.dir={run_dir}",
        "--no-progress",
    ]
    proc = subprocess.Popen(
        [*COMMAND, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.time() + 120
    while time.time() < deadline and not (run_dir / CHECKPOINT_FILE).exists():
        time.sleep(0.2)
    try:
        code = main(["train", "--resume", str(run_dir), "--no-progress"])
        err = capsys.readouterr().err
        assert code == 2
        (line,) = [x for x in err.splitlines() if x.startswith("marl-gn:")]
        assert f"is in use by process {proc.pid}" in line and "Traceback" not in err
        code = main(["train", "spread_maddpg", *tiny_overrides, f"run.dir={run_dir}"])
        assert code == 2 and "already holds a run" in capsys.readouterr().err
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
    assert proc.returncode == 130
    frames = load_checkpoint(run_dir / CHECKPOINT_FILE)["counters"]["frames"]  # where it stopped
    more = [f"control.total_frames={frames + 50}", "--no-progress"]  # one batch more
    assert main(["train", "--resume", str(run_dir), *more]) == 0, capsys.readouterr().err


def test_a_run_dir_with_run_files_but_no_recipe_is_refused(tiny_overrides, tmp_path, capsys):
    from marl_gn.cli import main

    run_dir = tmp_path / "stray"
    run_dir.mkdir()
    (run_dir / "metrics.csv").write_text("step,metric,value,wall_time\n")
    code = main(["train", "quickstart", *tiny_overrides, f"run.dir={run_dir}", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "holds metrics.csv but no recipe.yaml" in err
    assert sorted(p.name for p in run_dir.iterdir()) == ["metrics.csv"]  # left as it was


def test_resume_refuses_changes_it_cannot_honour_and_records_those_it_applies(
    tiny_overrides, tmp_path, capsys
):
    """In this process (``marl_gn.cli.main``, the code of the command without its imports)."""
    from marl_gn.cli import main

    run_dir = tmp_path / "run"
    args = ["train", "spread_maddpg", *tiny_overrides, f"run.dir={run_dir}", "--no-progress"]
    assert main(args) == 0, capsys.readouterr().err
    before = (run_dir / "recipe.yaml").read_text()
    for bad, listed in [
        (["env.num_agents=5"], "env.num_agents (3 -> 5)"),
        (
            ["seed=7", "control.replay.size=2000"],
            "seed (0 -> 7), control.replay.size (1000 -> 2000)",
        ),
        (["control.algorithm=ddpg"], "control.algorithm ('maddpg' -> 'ddpg')"),
    ]:
        capsys.readouterr()
        code = main(["train", "--resume", str(run_dir), *bad, "--no-progress"])
        err = capsys.readouterr().err
        assert code == 2 and "Traceback" not in err
        assert f"a resumed run cannot change {listed}" in err
        assert (run_dir / "recipe.yaml").read_text() == before  # nothing written
    resume = ["control.total_frames=300", "control.actor_lr=0.5", "--no-progress"]
    assert main(["train", "--resume", str(run_dir), *resume]) == 0, capsys.readouterr().err
    state = load_checkpoint(run_dir / CHECKPOINT_FILE)
    assert state["counters"]["frames"] == 300
    assert all(g["lr"] == 0.5 for g in state["optimizers"]["actor"]["param_groups"])
    recipe = (run_dir / "recipe.yaml").read_text()
    assert "# resumed at frame 200: control.actor_lr: 0.01 -> 0.5" in recipe
    assert "# resumed at frame 200: control.total_frames: 200 -> 300" in recipe
    cfg = load_recipe(run_dir / "recipe.yaml")
    assert (cfg.control.total_frames, cfg.control.actor_lr) == (300, 0.5)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("device=cuda", "device: 'cuda', but CUDA is not available on this machine"),
        ("control.embedding.checkpoint={missing}", "does not exist; give the predictor.pt"),
        ("control.embedding.checkpoint={folder}", "is a folder; give the predictor.pt"),
    ],
)
def test_an_unusable_device_or_embedding_file_is_one_line_and_leaves_no_run_folder(
    tiny_overrides, tmp_path, capsys, override, message
):
    import torch

    from marl_gn.cli import main

    if override.startswith("device") and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    root = tmp_path / "runs"
    override = override.format(missing=tmp_path / "none.pt", folder=tmp_path)
    frozen = [] if override.startswith("device") else ["control.embedding.mode=frozen"]
    args = ["train", "quickstart", *tiny_overrides, *frozen, override]
    code = main([*args, f"run.root={root}", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    (line,) = [x for x in err.splitlines() if x.startswith("marl-gn:")]
    assert message in line
    assert not root.exists()

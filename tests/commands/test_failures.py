"""Every failure a user meets, through the real ``marl-gn`` command: the exit code, the one-line
message and what is left on disk (docs/cli.md, "Exit codes and failures").

The cases follow the numbered list of bad inputs and faults that the command must handle; each
test names its case. Most cases run ``marl_gn.cli.main`` in this process (``in_process``: the
command's code, exit code and stderr, without the seconds of importing torch in a new process
for each case); a copied recipe, a resume of the real run, a run.dir that holds a run, the YAML
aliases (under a timeout), W&B without a server and a second Ctrl+C take the real command.
"""

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch

from commandline import COMMAND, TINY, overridden
from marl_gn.control import CHECKPOINT_FILE, load_checkpoint

ROOT = Path(__file__).resolve().parents[2]


def one_line_error(out, *fragments):
    """Exit 2, no traceback, and one ``marl-gn: error:`` line holding every fragment."""
    assert out.returncode == 2, (out.returncode, out.stdout, out.stderr)
    assert "Traceback" not in out.stderr, out.stderr
    errors = [line for line in out.stderr.splitlines() if line.startswith("marl-gn: error:")]
    assert len(errors) == 1, out.stderr
    for fragment in fragments:
        assert fragment in errors[0], errors[0]
    return errors[0]


def nothing_in(root: Path) -> bool:
    """No run folder under ``root`` (it may not exist at all)."""
    return not root.exists() or not any(p.name == "recipe.yaml" for p in root.rglob("*"))


@pytest.fixture(scope="module")
def trained(recipe_run):
    """A finished tiny run of the quickstart (gn_maddpg): the session's (``recipe_run``, which
    ``test_recipes.py`` and ``test_run_readers.py`` read too). The tests copy what they change."""
    return recipe_run("quickstart")[2]


@pytest.fixture
def in_process(capsys):
    """``marl-gn ARGS`` as ``marl_gn.cli.main`` runs it in this process; returns a
    ``CompletedProcess`` (exit code, stdout, stderr) as the ``marl_gn`` fixture does."""
    from marl_gn.cli import main

    def run(*args):
        capsys.readouterr()
        try:
            code = main(list(args))
        except SystemExit as exit:  # argparse's --help and usage errors, as the process exits
            code = exit.code
        out, err = capsys.readouterr()
        return subprocess.CompletedProcess(args, code, out, err)

    return run


def copy_run(trained, tmp_path, name="copy"):
    dest = tmp_path / name
    shutil.copytree(trained, dest)
    (dest / ".lock").unlink(missing_ok=True)
    return dest


# 1. A recipe outside the repository extends the shipped ones.
def test_1_a_copied_recipe_extends_the_shipped_base(marl_gn, tmp_path):
    shutil.copy(ROOT / "marl_gn" / "recipes" / "quickstart.yaml", tmp_path / "q.yaml")
    out = marl_gn("show", str(tmp_path / "q.yaml"), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "algorithm: gn_maddpg" in out.stdout


# 2. --resume compares its overrides with the saved recipe.
def test_2_resume_refuses_a_change_of_model_task_or_data(marl_gn, trained, tmp_path):
    run_dir = copy_run(trained, tmp_path)
    before = (run_dir / "recipe.yaml").read_text()
    out = marl_gn("train", "--resume", str(run_dir), "env.num_agents=5", "seed=7")
    one_line_error(out, "env.num_agents (3 -> 5)", "seed (0 -> 7)")
    assert (run_dir / "recipe.yaml").read_text() == before


# 3. Expected failures: one line, exit 2, and no run folder left by a run that never started.
FILE_CASES = {
    "missing": None,
    "folder": "dir",
    "random bytes": b"\x00\x01random bytes" * 10,
    "truncated": "truncated",
    "wrong kind": "training checkpoint",
}


def _bad_file(kind: str, tmp_path: Path, trained: Path) -> Path:
    path = tmp_path / "bad.pt"
    content = FILE_CASES[kind]
    if content == "dir":
        path.mkdir()
    elif content == "truncated":
        path.write_bytes((trained / CHECKPOINT_FILE).read_bytes()[:4000])
    elif content == "training checkpoint":
        shutil.copy(trained / CHECKPOINT_FILE, path)
    elif content is not None:
        path.write_bytes(content)
    return path


@pytest.mark.parametrize("kind", list(FILE_CASES))
def test_3_a_bad_frozen_embedding_checkpoint(in_process, trained, tmp_path, kind):
    path = _bad_file(kind, tmp_path, trained)
    root = tmp_path / "runs"
    out = in_process(
        "train",
        "quickstart",
        "control.embedding.mode=frozen",
        f"control.embedding.checkpoint={path}",
        f"run.root={root}",
        "--no-progress",
    )
    one_line_error(out, "bad.pt")
    assert nothing_in(root)


@pytest.mark.parametrize("content", ["empty", "truncated", "wrong kind"])
@pytest.mark.parametrize("command", ["resume", "evaluate"])
def test_3_a_bad_checkpoint_to_resume_or_evaluate(in_process, trained, tmp_path, content, command):
    run_dir = copy_run(trained, tmp_path)
    checkpoint = run_dir / CHECKPOINT_FILE
    if content == "empty":
        checkpoint.write_bytes(b"")
    elif content == "truncated":
        checkpoint.write_bytes(checkpoint.read_bytes()[:4000])
    else:
        torch.save({"weights": torch.ones(3)}, checkpoint)
    left = sorted(p.name for p in run_dir.iterdir())
    args = ["train", "--resume"] if command == "resume" else ["evaluate"]
    out = in_process(
        *args, str(run_dir), "--no-progress" if command == "resume" else "--episodes=2"
    )
    one_line_error(out, f"{checkpoint}: ", "marl_gn training checkpoint")
    assert sorted(p.name for p in run_dir.iterdir() if p.name != ".lock") == [
        n for n in left if n != ".lock"
    ]


@pytest.mark.parametrize(
    "overrides, fragments",
    [
        (["device=cuda"], ["device", "CUDA is not available"]),
        (["env.task_kwargs.foo=1"], ["env: task_kwargs", "no argument 'foo'"]),
        (["name=" + "n" * 300], ["name: a name of 300 characters", "at most 100"]),
        (["name=.."], ["name"]),
        (["control.actor_lr=.inf"], ["control.actor_lr"]),
        (["seed=1", "seed=2"], ["seed: is given twice"]),
    ],
    ids=["no-cuda", "task-kwargs", "long-name", "dotdot-name", "inf", "duplicate"],
)
def test_3_settings_refused_leave_no_run_folder(in_process, tmp_path, overrides, fragments):
    root = tmp_path / "runs"
    out = in_process("train", "quickstart", *overrides, f"run.root={root}", "--no-progress")
    one_line_error(out, *fragments)
    assert nothing_in(root)


def test_3_a_size_for_a_task_of_fixed_size(in_process, tmp_path):
    root = tmp_path / "runs"
    out = in_process(
        "train", "speaker_listener_maddpg", "env.num_agents=3", f"run.root={root}", "--no-progress"
    )
    one_line_error(out, "num_agents", "fixed number of agents")
    assert nothing_in(root)


def test_3_run_dir_of_an_existing_run(marl_gn, trained, tmp_path):
    run_dir = copy_run(trained, tmp_path)
    before = {p.name: p.stat().st_mtime for p in run_dir.iterdir()}
    out = marl_gn("train", "quickstart", f"run.dir={run_dir}", "--no-progress")
    one_line_error(out, "run.dir", "already holds a run")
    assert {p.name: p.stat().st_mtime for p in run_dir.iterdir()} == before


def test_3_a_run_root_that_cannot_be_written(in_process, tmp_path):
    if os.geteuid() == 0:  # root writes anywhere but in sysfs, which is read-only
        root = Path("/sys/marl_gn_runs")
    else:
        (tmp_path / "ro").mkdir(mode=0o555)
        root = tmp_path / "ro" / "runs"
    out = in_process("train", "quickstart", f"run.root={root}", "--no-progress")
    one_line_error(out, "run.root: cannot create the run folder", "choose a folder")
    assert not root.exists()


def test_3_a_file_in_the_path_of_run_root(in_process, tmp_path):
    (tmp_path / "file").write_text("x")
    out = in_process("train", "quickstart", f"run.root={tmp_path / 'file' / 'runs'}")
    one_line_error(out, "run.root: cannot create the run folder")


def test_3_a_full_disk_stops_with_the_metrics_and_no_torn_file(in_process, tmp_path):
    run_dir = tmp_path / "run"
    out = in_process(
        "train",
        "quickstart",
        *TINY,
        "control.checkpoint.keep_free_mb=1e12",  # more than any disk: the check refuses
        f"run.dir={run_dir}",
        "--no-progress",
    )
    one_line_error(out, "checkpoint.pt: a checkpoint of", "keep_free_mb", "free space")
    assert (run_dir / "metrics.csv").is_file()  # the run started: its folder stays
    assert not (run_dir / CHECKPOINT_FILE).exists()
    assert not list(run_dir.glob(".checkpoint.pt.*.tmp"))


@pytest.mark.parametrize(
    "text, fragment",
    [("extends: 3\n", "extends"), (b"name: caf\xe9\n", "not UTF-8")],
    ids=["extends-int", "latin-1"],
)
def test_3_recipe_files_that_cannot_be_read(marl_gn, tmp_path, text, fragment):
    path = tmp_path / "r.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    one_line_error(marl_gn("show", str(path)), "r.yaml", fragment)


# 4. Checkpoints hold the filled rows of the buffer and only the keys of a transition.
def test_4_a_checkpoint_holds_the_filled_rows_without_derived_keys(trained):
    state = load_checkpoint(trained / CHECKPOINT_FILE)
    storage = state["buffer"]["_storage"]
    assert storage["len"] == 200  # the frames collected, not control.replay.size (1000)
    rows = storage["rows"]
    assert rows["agents"]["observation"].shape[0] == 200
    assert {"actor_input", "actor_param", "embedding", "episode_reward"}.isdisjoint(rows["agents"])
    assert "metrics" not in rows and "metrics" not in rows["next"]
    assert {"observation", "action", "node_state", "gn_hidden"} <= set(rows["agents"])


# 5 and 6: the run folder lock and run.dir with stray files are tested in test_train.py.


# 7. Paths that would leave their folder.
def test_7_a_sweep_value_that_leaves_the_sweep_folder(in_process, tmp_path):
    out = in_process(
        "sweep",
        "quickstart",
        "--seeds",
        "0",
        "logger.wandb.group=../../../x,b",
        *TINY,
        "--dir",
        str(tmp_path / "sweep"),
    )
    one_line_error(out, "logger.wandb.group")
    assert not (tmp_path / "x").exists() and nothing_in(tmp_path)


# 8. A memory estimate before allocating.
def test_8_a_replay_buffer_that_cannot_fit_is_refused_with_the_estimate(in_process, tmp_path):
    root = tmp_path / "runs"
    out = in_process("train", "quickstart", "env.num_agents=200", f"run.root={root}")
    one_line_error(
        out, "control.replay.size: training needs about", "the replay buffer", "GiB available"
    )
    assert nothing_in(root)


# 9. YAML aliases do not expand without bound.
def test_9_nested_aliases_are_refused(marl_gn, tmp_path):
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    path = tmp_path / "bomb.yaml"
    path.write_text("env:\n  task_kwargs:\n" + "".join(f"    {line}\n" for line in lines))
    one_line_error(marl_gn("show", str(path), timeout=60), "bomb.yaml", "aliases")


# 10. W&B online without a network or credentials fails fast.
def test_10_wandb_online_without_a_server_is_one_line(marl_gn, tmp_path):
    env = {**os.environ, "WANDB_BASE_URL": "http://127.0.0.1:9", "WANDB_API_KEY": "x" * 40}
    env.pop("WANDB_MODE", None)
    root = tmp_path / "runs"
    out = marl_gn(
        "train",
        "quickstart",
        *TINY,
        "logger.backends=[wandb]",
        "logger.wandb.mode=online",
        f"run.root={root}",
        "--no-progress",
        env=env,
        timeout=120,
    )
    one_line_error(out, "logger.wandb.mode: online", "does not answer")
    assert nothing_in(root)


# 11. The smaller items.
def test_11_an_empty_sweep_grid_is_refused(in_process, tmp_path):
    out = in_process("sweep", "quickstart", "--seeds", "0", "seed=[]", "--dir", str(tmp_path / "s"))
    one_line_error(out, "seed")


def test_11_a_warmup_longer_than_the_run_says_so(in_process, tmp_path):
    out = in_process(
        "train",
        "quickstart",
        *overridden(TINY, ["control.warmup_frames=400"]),
        f"run.dir={tmp_path / 'run'}",
        "--no-progress",
    )
    assert out.returncode == 0, out.stderr
    assert "makes no update" in out.stderr


def test_11_overrides_after_the_options(in_process, tmp_path):
    out = in_process("show", "quickstart", "--help")
    assert out.returncode == 0
    run_dir = tmp_path / "run"
    out = in_process("train", "quickstart", "--no-progress", *TINY, f"run.dir={run_dir}", "seed=1")
    assert out.returncode == 0, out.stderr
    assert "seed: 1" in (run_dir / "recipe.yaml").read_text()


def test_11_a_second_ctrl_c_exits_130_without_a_traceback(tmp_path):
    run_dir = tmp_path / "run"
    args = overridden(TINY, ["control.total_frames=1000000", "control.checkpoint.every_frames=50"])
    proc = subprocess.Popen(
        [*COMMAND, "train", "spread_maddpg", *args, f"run.dir={run_dir}", "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    deadline = time.monotonic() + 120
    while not (run_dir / CHECKPOINT_FILE).exists() and time.monotonic() < deadline:
        time.sleep(0.2)  # training, and writing a checkpoint after every batch
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert load_checkpoint(run_dir / CHECKPOINT_FILE)["counters"]["frames"] > 0  # a whole file
    assert not list(run_dir.glob(".checkpoint.pt.*.tmp"))


# Unexpected errors keep the run folder, with their traceback in its log.
def test_an_unexpected_error_keeps_the_folder_and_logs_its_traceback(tmp_path):
    from marl_gn.commands.common import new_run
    from marl_gn.config import load_recipe

    cfg = load_recipe("quickstart", [f"run.root={tmp_path / 'runs'}"], command="train")
    with pytest.raises(ZeroDivisionError), new_run(cfg) as run_dir:
        _ = 1 / 0  # a bug
    log = (run_dir / "log.txt").read_text()
    assert "unexpected error" in log and "Traceback" in log and "ZeroDivisionError" in log
    assert (run_dir / "recipe.yaml").is_file()


def test_an_expected_error_before_any_result_removes_only_what_the_run_made(tmp_path):
    from marl_gn.commands.common import new_run
    from marl_gn.config import RecipeError, load_recipe

    mine = tmp_path / "mine"  # a run.dir that was there before, with a file of the user's
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    cfg = load_recipe("quickstart", [f"run.dir={mine}"], command="train")
    with pytest.raises(RecipeError), new_run(cfg):
        raise RecipeError("a setting the simulator refuses", source="env")
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    root = tmp_path / "root"
    (root / "quickstart").mkdir(parents=True)
    (root / "quickstart" / "other").mkdir()  # another run beside it stays
    cfg = load_recipe("quickstart", [f"run.root={root}"], command="train")
    with pytest.raises(RecipeError), new_run(cfg):
        raise RecipeError("a setting the simulator refuses", source="env")
    assert [p.name for p in (root / "quickstart").iterdir()] == ["other"]

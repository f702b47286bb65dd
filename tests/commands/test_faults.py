"""Issue 25, kinds 2 and 4, through ``marl-gn``: numbers that are never silently wrong, and
messages that say what to do (docs/cli.md, "Exit codes and failures").

Each example of the issue is a test. Most call ``marl_gn.cli.main`` in this process (the command
as the console script runs it, without paying its imports again); the cases about what reaches
stderr from a fresh process (a warning of torch at import, a warning from the metrics reader) and
about another process holding the run folder run the real ``marl-gn``.
"""

import shutil
import subprocess
import time
from pathlib import Path

import pytest
import torch

from commandline import COMMAND, TINY, overridden
from marl_gn.cli import main
from marl_gn.control import CHECKPOINT_FILE, load_checkpoint, save_checkpoint

ROOT = Path(__file__).resolve().parents[2]


def one_line_error(err: str, *fragments: str, code: int = 2, returned: int = 2) -> str:
    """No traceback and one ``marl-gn: error:`` line holding every fragment and a ``; what to
    do`` part."""
    assert returned == code, err
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("marl-gn: error:")]
    assert len(errors) == 1, err
    for fragment in fragments:
        assert fragment in errors[0], errors[0]
    assert "; " in errors[0], errors[0]  # the documented "<what is wrong>; <what to do>"
    return errors[0]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A finished tiny run of the quickstart (gn_maddpg), made once for the module."""
    run_dir = tmp_path_factory.mktemp("trained") / "run"
    assert main(["train", "quickstart", *TINY, f"run.dir={run_dir}", "--no-progress"]) == 0
    return run_dir


def copy_run(trained: Path, tmp_path: Path, name: str = "copy") -> Path:
    dest = tmp_path / name
    shutil.copytree(trained, dest)
    (dest / ".lock").unlink(missing_ok=True)
    return dest


def _cut_last_eval_return(run_dir: Path) -> tuple[int, str]:
    """Cut ``metrics.csv`` two characters into the value of its last ``eval/return`` row, as a
    kill while writing it does; returns that row's step and whole value."""
    path = run_dir / "metrics.csv"
    data = path.read_bytes()
    start = data.rindex(b",eval/return,")
    step = int(data[data.rindex(b"\n", 0, start) + 1 : start])
    value = data[start:].split(b",")[2].decode()
    path.write_bytes(data[: start + len(",eval/return,") + 2])
    return step, value


# Kind 2: numbers that are silently wrong.
def test_plot_leaves_out_a_last_line_cut_mid_value_and_says_so(trained, tmp_path, capsys):
    run_dir = copy_run(trained, tmp_path)
    step, value = _cut_last_eval_return(run_dir)  # "-2" of "-20.716"
    assert main(["plot", str(run_dir), "--out", str(tmp_path / "p.png")]) == 0
    (line,) = capsys.readouterr().err.splitlines()  # one warning
    assert "metrics.csv: its last line has no line end" in line and "left out" in line
    rows = [r.split(",") for r in (tmp_path / "curves.csv").read_text().splitlines()[1:]]
    returns = {int(r[2]): float(r[4]) for r in rows if r[1] == "eval/return"}
    assert step not in returns and float(value[:2]) not in returns.values()
    assert returns  # the whole rows are plotted


def test_sweep_summaries_read_the_whole_rows_of_a_cut_file(trained, tmp_path):
    from marl_gn.sweep.summary import final_metrics

    run_dir = copy_run(trained, tmp_path)
    before = final_metrics(run_dir, "train")
    _cut_last_eval_return(run_dir)
    after = final_metrics(run_dir, "train")
    assert after["eval/return"] != before["eval/return"]  # the earlier, whole, evaluation
    assert set(after) == set(before)


def test_a_nan_policy_stops_training_before_storing_a_transition(trained, tmp_path, capsys):
    run_dir = copy_run(trained, tmp_path)
    state = load_checkpoint(run_dir / CHECKPOINT_FILE)
    for name, value in state["algo"].items():  # the actors' last layer: NaN actions
        if name.endswith("module.4.bias") and "target" not in name:
            state["algo"][name] = torch.full_like(value, float("nan"))
    save_checkpoint(run_dir / CHECKPOINT_FILE, state)
    checkpoint = (run_dir / CHECKPOINT_FILE).read_bytes()
    rows = (run_dir / "metrics.csv").read_text()
    code = main(["train", "--resume", str(run_dir), "control.total_frames=300", "--no-progress"])
    one_line_error(
        capsys.readouterr().err,
        "step: group 'agents': 30 of 30 action values are NaN or Inf",
        "no world was stepped",
        f"the last good checkpoint is {run_dir / CHECKPOINT_FILE}",
        code=1,
        returned=code,
    )
    assert (run_dir / CHECKPOINT_FILE).read_bytes() == checkpoint  # nothing stored after it
    assert (run_dir / "metrics.csv").read_text() == rows


# Kind 4: messages that say what to do, and refusals that are fast.
def test_plot_out_below_a_regular_file(trained, tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    code = main(["plot", str(trained), "--out", str(tmp_path / "afile" / "o.png")])
    one_line_error(
        capsys.readouterr().err,
        f"--out: {tmp_path / 'afile'} is a file, where a folder is needed",
        "choose another --out",
        returned=code,
    )
    assert (tmp_path / "afile").read_text() == "x"


def test_run_dir_that_is_a_regular_file(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    code = main(["train", "quickstart", f"run.dir={tmp_path / 'afile'}", "--no-progress"])
    line = one_line_error(
        capsys.readouterr().err,
        "run.dir: cannot create the run folder",
        "a file is there, where a folder is needed",
        "choose another path",
        returned=code,
    )
    assert "Errno" not in line and (tmp_path / "afile").read_text() == "x"


def test_a_metrics_file_that_is_not_one_names_the_line(trained, tmp_path, capsys):
    run_dir = copy_run(trained, tmp_path)
    with (run_dir / "metrics.csv").open("a") as f:
        f.write("300,eval/return\n")  # a short row, as a hand edit leaves
    code = main(["plot", str(run_dir), "--out", str(tmp_path / "p.png")])
    line = one_line_error(
        capsys.readouterr().err,
        "metrics.csv: line ",
        "is not a metrics row (step,metric,value,wall_time): '300,eval/return'",
        "remove or fix that line",
        returned=code,
    )
    assert "TypeError" not in line


def test_evaluate_of_nothing_says_what_to_give_and_no_warning_of_torch_comes_first(
    marl_gn, tmp_path
):
    out = marl_gn("evaluate", str(tmp_path / "nothing"))  # torchrl imports: torch.jit warns
    assert out.returncode == 2
    assert out.stderr.splitlines() == [
        f"marl-gn: error: marl-gn evaluate: no checkpoint in {tmp_path / 'nothing'} (no run "
        "there); give the folder of a `marl-gn train` run, which holds recipe.yaml and "
        "checkpoint.pt"
    ]


@pytest.mark.parametrize("folder", ["no checkpoint yet", "a prediction run"])
def test_evaluate_without_a_checkpoint_says_what_to_give(trained, tmp_path, capsys, folder):
    run_dir = copy_run(trained, tmp_path)
    (run_dir / CHECKPOINT_FILE).unlink()
    hint = "evaluate it once it has one"
    if folder == "a prediction run":
        (run_dir / "predictor.pt").write_bytes(b"")
        hint = "evaluate takes the folder of a `marl-gn train` run"
    code = main(["evaluate", str(run_dir), "--episodes=2"])
    one_line_error(capsys.readouterr().err, f"no checkpoint in {run_dir}", hint, returned=code)


def test_predict_with_an_argument_the_simulator_refuses(tmp_path, capsys):
    root = tmp_path / "runs"
    code = main(["predict", "predict_state_gn", "env.task_kwargs.foo=1", f"run.root={root}"])
    one_line_error(capsys.readouterr().err, "env: task_kwargs:", "no argument 'foo'", returned=code)
    assert not root.exists()  # the run never started: its folder is removed


def test_resume_of_another_runs_checkpoint_names_the_weight_not_a_tensordict(
    trained, tmp_path, capsys
):
    run_dir = copy_run(trained, tmp_path)
    state = load_checkpoint(run_dir / CHECKPOINT_FILE)
    name = next(k for k in state["algo"] if "value_network_params" in k and k.endswith("weight"))
    rows, cols = state["algo"][name].shape
    state["algo"][name] = torch.zeros(rows, cols + 6)  # a critic of a 4-agent run, say
    save_checkpoint(run_dir / CHECKPOINT_FILE, state)
    longer = "control.total_frames=250"  # a finished run's resume is refused before its file
    code = main(["train", "--resume", str(run_dir), longer, "--no-progress"])
    line = one_line_error(
        capsys.readouterr().err,
        f"{run_dir / CHECKPOINT_FILE}: does not fit the run's recipe.yaml",
        f"{name}: of shape [{rows}, {cols + 6}] in the file, [{rows}, {cols}] for the recipe",
        "put back this run's own checkpoint.pt",
        returned=code,
    )
    assert "TensorDict" not in line


def test_resume_of_a_folder_before_its_first_checkpoint(tmp_path, capsys):
    run_dir = tmp_path / "run"
    args = overridden(
        TINY, ["control.total_frames=100000", "control.checkpoint.every_frames=100000"]
    )
    proc = subprocess.Popen(
        [*COMMAND, "train", "spread_maddpg", *args, f"run.dir={run_dir}", "--no-progress"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=ROOT,
    )
    try:
        deadline = time.monotonic() + 120
        lock = run_dir / ".lock"
        while not (lock.exists() and lock.read_text().strip() == str(proc.pid)):
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.1)
        code = main(["train", "--resume", str(run_dir), "--no-progress"])
        one_line_error(
            capsys.readouterr().err,
            f"is in use by process {proc.pid}",
            "wait for it to finish or stop it",
            returned=code,
        )
    finally:
        proc.kill()  # as kill -9 would: the folder stays, without a checkpoint
        proc.wait(timeout=60)
    assert not (run_dir / CHECKPOINT_FILE).exists()
    code = main(["train", "--resume", str(run_dir), "--no-progress"])
    one_line_error(
        capsys.readouterr().err,
        "no checkpoint to resume in",
        "the run stopped before its first checkpoint",
        f"`marl-gn train {run_dir / 'recipe.yaml'} run.dir=<a new folder>`",
        returned=code,
    )
    again = tmp_path / "again"
    assert main(["show", str(run_dir / "recipe.yaml"), f"run.dir={again}"]) == 0  # it loads
    assert f"dir: {again}" in capsys.readouterr().out


def test_a_recipe_too_large_is_refused_at_once_with_its_own_message(tmp_path, capsys):
    path = tmp_path / "big.yaml"
    lines = "".join(f"    k{i}: {i}\n" for i in range(20_000))  # plain keys, no alias
    path.write_text("env:\n  task_kwargs:\n" + lines)
    code = main(["show", str(path)])
    line = one_line_error(
        capsys.readouterr().err,
        f"{path}: is {path.stat().st_size / 1e3:.0f} kB, larger than a recipe may be (100 kB",
        "give the recipe file you meant",
        returned=code,
    )
    assert "alias" not in line

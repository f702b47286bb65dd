"""SIGINT and SIGTERM at every moment of a command's life, through the real ``marl-gn``.

Each moment is reached by an observable marker rather than a sleep: the command's own handler
being set (``SigCgt`` in ``/proc/PID/status``: its first imports), a line on stderr (``run
folder:``), a file (a sweep job's first checkpoint, a checkpoint replaced). Whatever the moment,
the outcome is the one docs/cli.md promises: exit code 130, one ``marl-gn: interrupted`` line, no
traceback, and either no run folder or one that ``--resume`` continues. A signal that lands later
than its marker (a race) is judged by the same promise, for the moment it hit.

The commands of the first moments run at once (a module fixture), so that their imports overlap:
every command at start-up, train just spawned, train and predict once their folder is made, a
sweep job in its loop, and these three again after their line, as Python tears them down (the
exit code stays). The later moments run in this process, where the imports are paid: the job's
run resumed and stopped at its last checkpoint or in its final evaluation, then resumed to its
end, and a sweep job stopped before its first result.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from commandline import COMMAND, TINY, overridden
from marl_gn.cli import main
from marl_gn.control import CHECKPOINT_FILE, load_checkpoint
from marl_gn.runs.metrics import read_metrics

ROOT = Path(__file__).resolve().parents[2]
LONG = overridden(TINY, ["control.total_frames=1000000", "control.checkpoint.every_frames=50"])
"""A tiny run that would go on for long, with a checkpoint after every batch."""
PREDICT = [  # a prediction run that would go on for long
    "predict.iterations=100000",
    "predict.episodes_per_refresh=2",
    "predict.eval_episodes=2",
    "predict.horizon=5",
    "predict.window=2",
    "predict.progress=false",
    "logger.console=false",
]
TIMEOUT = 180
INT, TERM = signal.SIGINT, signal.SIGTERM

pytestmark = pytest.mark.skipif(
    not Path("/proc/self/status").is_file(), reason="reads signal masks from /proc (Linux)"
)


def handles(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has set a handler of its own for ``sig`` (``SigCgt``)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(mask, 16) >> (sig - 1) & 1)


def holds(condition, *args) -> bool:
    """``condition(*args)``, false while the files it looks at are being made or removed."""
    try:
        return bool(condition(*args))
    except OSError:
        return False


@dataclass
class Outcome:
    returncode: int
    stdout: str
    stderr: str


class Command:
    """A ``marl-gn`` process whose output is read as it comes, sent ``sig`` once ``when(self)``
    holds (``when=None``: right after it is spawned), then ``then`` (a signal) once it said its
    last ``marl-gn:`` line, while Python tears it down."""

    def __init__(self, *args: str, sig: int, when=None, then: int | None = None) -> None:
        self.args = args
        self.proc = subprocess.Popen(
            [*COMMAND, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
        )
        self.out: dict[str, list[str]] = {"stdout": [], "stderr": []}
        self.sent: list[int] = []
        steps = [(sig, when)] + ([(then, lambda c: c.said("marl-gn: "))] if then else [])
        self._threads = [threading.Thread(target=self._read, args=(n,)) for n in self.out]
        self._threads.append(threading.Thread(target=self._signal, args=(steps,)))
        for thread in self._threads:
            thread.daemon = True
            thread.start()

    def _read(self, name: str) -> None:
        for line in getattr(self.proc, name):
            self.out[name].append(line)

    def _signal(self, steps) -> None:
        deadline = time.monotonic() + TIMEOUT
        for sig, when in steps:
            while self.proc.poll() is None and time.monotonic() < deadline:
                if when is None or holds(when, self):
                    self.proc.send_signal(sig)
                    self.sent.append(sig)
                    break
                time.sleep(0.02)

    def said(self, text: str, stream: str = "stderr") -> bool:
        return any(text in line for line in list(self.out[stream]))

    def finish(self) -> Outcome:
        """Wait for the end; fail when it ended before its (first) moment."""
        self.proc.wait(timeout=TIMEOUT)
        for thread in self._threads:
            thread.join(timeout=10)
        out = Outcome(
            self.proc.returncode, "".join(self.out["stdout"]), "".join(self.out["stderr"])
        )
        assert self.sent, f"marl-gn {' '.join(self.args)}: ended before its moment: {out}"
        return out


def interrupted(out: Outcome) -> str:
    """Exit 130, no traceback, one ``marl-gn:`` line (``marl-gn: interrupted...``); the line."""
    assert out.returncode == 130, (out.returncode, out.stderr)
    assert "Traceback" not in out.stderr and "Error" not in out.stderr, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.startswith("marl-gn:")]
    assert len(lines) == 1 and lines[0].startswith("marl-gn: interrupted"), out.stderr
    return lines[0]


def checkpoint_frames(run_dir: Path) -> int:
    """The frames of the run's checkpoint, which loads (whole), with no torn file beside it."""
    assert not list(run_dir.glob(".checkpoint.pt.*.tmp"))
    return int(load_checkpoint(run_dir / CHECKPOINT_FILE)["counters"]["frames"])


def gone_or_resumable(line: str, run_dir: Path) -> str:
    """No run folder (and the line says it removed it), or one with a whole checkpoint (and the
    line says how to resume it)."""
    if not run_dir.exists():
        assert line.endswith(f"the run had no result yet: removed {run_dir}"), line
        return "gone"
    checkpoint_frames(run_dir)
    assert line.endswith(f"continue with: marl-gn train --resume {run_dir}"), line
    return "resumable"


def no_run_in(root: Path) -> bool:
    return not root.exists() or not any(p.name == "recipe.yaml" for p in root.rglob("*"))


STARTING = {  # a command's first imports, its handler set: any path will do, none is read
    ("train", INT): ("train", "quickstart", "run.dir={tmp}/run"),
    ("train", TERM): ("train", "quickstart", "run.dir={tmp}/run"),
    ("predict", TERM): ("predict", "predict_state_gn", "run.dir={tmp}/run"),
    ("evaluate", INT): ("evaluate", "{tmp}/run"),
    ("sweep", TERM): ("sweep", "quickstart", "--dir", "{tmp}/sweep"),
    ("plot", INT): ("plot", "{tmp}/run"),
}


def stop(commands) -> None:
    """Kill what a failed test left running."""
    for command in commands:
        if command.proc.poll() is None:
            command.proc.kill()
            command.proc.wait()


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """Step 1, all at once: each command at start-up, train just spawned, train and predict
    once their folder is made, a sweep job once it wrote its first checkpoint; the last three
    get a second signal after their line, while Python tears torch down (seconds)."""
    tmp = tmp_path_factory.mktemp("first")
    made = lambda c: c.said("run folder:")  # noqa: E731
    commands = {
        "spawned": Command("train", "quickstart", f"run.dir={tmp / 'spawned'}", sig=TERM),
        "made": Command(
            "train", "quickstart", *LONG, f"run.dir={tmp / 'made'}", sig=TERM, when=made, then=INT
        ),
        "predict made": Command(
            "predict",
            "predict_state_gn",
            *PREDICT,
            f"run.dir={tmp / 'predict'}",
            sig=TERM,
            when=made,
            then=TERM,
        ),
        "sweep job": Command(
            "sweep",
            "quickstart",
            *LONG,
            "--dir",
            str(tmp / "sweep"),
            sig=TERM,
            when=lambda c: any((tmp / "sweep").rglob(CHECKPOINT_FILE)),
            then=INT,
        ),
    }
    for (name, sig), template in STARTING.items():
        args = [a.format(tmp=tmp / f"{name}-{sig.name}") for a in template]
        commands[name, sig] = Command(*args, sig=sig, when=lambda c: handles(c.proc.pid, TERM))
    yield tmp, commands
    stop(commands.values())


def test_a_signal_during_the_first_imports_of_every_command(first):
    tmp, commands = first
    for name, sig in STARTING:
        out = commands[name, sig].finish()
        assert interrupted(out) == "marl-gn: interrupted", (name, sig)
        assert out.stdout == ""
        assert not (tmp / f"{name}-{sig.name}").exists()  # nothing written


def test_sigterm_right_after_spawn_leaves_nothing(first):
    tmp, commands = first
    out = commands["spawned"].finish()
    if out.returncode == -TERM:  # before marl-gn's first line: the interpreter's default
        assert out.stderr == ""
    else:
        interrupted(out)
    assert not (tmp / "spawned").exists()


def test_sigterm_once_the_folder_is_made_removes_it(first):
    tmp, commands = first
    line = interrupted(commands["made"].finish())
    assert gone_or_resumable(line, tmp / "made") == "gone"  # the loop is seconds of imports away
    assert commands["made"].sent in ([TERM, INT], [TERM])  # (unless it was gone by then)


def test_predict_interrupted_leaves_no_folder_its_metrics_or_a_resumable_run(first):
    from marl_gn.prediction.checkpoint import CHECKPOINT_FILE, load_prediction_checkpoint

    tmp, commands = first
    run_dir = tmp / "predict"
    line = interrupted(commands["predict made"].finish())
    if (run_dir / CHECKPOINT_FILE).exists():  # it got as far as its loop
        assert line.endswith(f"continue with: marl-gn predict --resume {run_dir}"), line
        assert not list(run_dir.glob(f".{CHECKPOINT_FILE}.*.tmp"))
        assert load_prediction_checkpoint(run_dir / CHECKPOINT_FILE)["counters"]["iteration"] > 0
    elif run_dir.exists():  # it got as far as its first metrics row
        assert line.startswith(f"marl-gn: interrupted; {run_dir} keeps the metrics so far"), line
        assert read_metrics(run_dir)
    else:
        assert line.endswith(f"the run had no result yet: removed {run_dir}"), line


def test_a_sweep_job_in_its_loop_leaves_a_resumable_run(first):
    tmp, commands = first
    interrupted(commands["sweep job"].finish())
    sweep = tmp / "sweep"
    assert "Runs not done" in (sweep / "summary.md").read_text()  # the summary is written
    (job,) = [p.parent for p in sweep.rglob("recipe.yaml")]
    assert "status: interrupted" in (job / "job.yaml").read_text()
    assert checkpoint_frames(job) > 0


@contextmanager
def signal_when(ready, sig: int) -> Iterator[threading.Event]:
    """Within the block, a thread sends ``sig`` to this process once ``ready()`` holds; the
    event: sent. The block holds a handler that ignores ``sig``, so that a signal that comes
    after the command ended fails the test instead of stopping pytest."""
    sent, stop = threading.Event(), threading.Event()

    def wait_and_send():
        while not stop.is_set():
            if holds(ready):
                os.kill(os.getpid(), sig)
                sent.set()
                return
            time.sleep(0.005)

    old = signal.signal(sig, lambda *_: None)
    thread = threading.Thread(target=wait_and_send, daemon=True)
    thread.start()
    try:
        yield sent
    finally:
        stop.set()
        thread.join()
        signal.signal(sig, old)


@pytest.fixture(scope="module")
def sweep_run(first):
    """The run of the sweep job stopped in its loop, and its checkpoint's frames."""
    tmp, commands = first
    commands["sweep job"].finish()
    (run_dir,) = [p.parent for p in (tmp / "sweep").rglob("recipe.yaml")]
    return run_dir, checkpoint_frames(run_dir)


def test_a_signal_at_the_last_checkpoint_or_in_the_final_evaluation_keeps_it_resumable(
    sweep_run, capsys
):
    """In this process: the job's run resumed for one more batch, SIGTERM once its checkpoint
    is replaced (the last one): it lands in the loop's end or in the final evaluation."""
    run_dir, frames = sweep_run
    checkpoint = run_dir / CHECKPOINT_FILE
    inode = checkpoint.stat().st_ino
    replaced = lambda: checkpoint.exists() and checkpoint.stat().st_ino != inode  # noqa: E731
    args = [f"control.total_frames={frames + 50}", "control.eval.final_episodes=10000"]
    with signal_when(replaced, TERM) as sent:
        code = main(["train", "--resume", str(run_dir), *args, "--no-progress"])
    out = capsys.readouterr()
    assert sent.is_set()
    line = interrupted(Outcome(code, out.out, out.err))
    assert gone_or_resumable(line, run_dir) == "resumable"
    assert checkpoint_frames(run_dir) == frames + 50  # resumed: the last batch's checkpoint
    assert not any(name.startswith("final/") for name in read_metrics(run_dir))


def test_the_interrupted_run_resumes_to_its_end(sweep_run, capsys):
    run_dir, frames = sweep_run
    args = [f"control.total_frames={frames + 50}", "control.eval.final_episodes=2"]
    assert main(["train", "--resume", str(run_dir), *args, "--no-progress"]) == 0
    assert checkpoint_frames(run_dir) == frames + 50
    final = read_metrics(run_dir)["final/return"]
    assert [step for step, _ in final] == [frames + 50]  # evaluated once, at the end


def test_a_sweep_job_before_its_first_result_leaves_no_run(tmp_path, capsys):
    """In this process: SIGTERM once the job folder has its job.yaml (it builds, then trains)."""
    sweep = tmp_path / "sweep"
    with signal_when(lambda: any(sweep.rglob("job.yaml")), TERM) as sent:
        before = signal.getsignal(TERM)
        assert main(["sweep", "quickstart", *LONG, "--dir", str(sweep)]) == 130
        assert sent.is_set() and signal.getsignal(TERM) is before  # the handlers are put back
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.splitlines()[-1] == "marl-gn: interrupted"
    if any(sweep.rglob(CHECKPOINT_FILE)):  # the job got as far as its first checkpoint
        (job,) = [p.parent for p in sweep.rglob("recipe.yaml")]
        checkpoint_frames(job)
    else:  # no run folder, no job.yaml: the summary counts the job as missing
        assert no_run_in(sweep) and not any(sweep.rglob("job.yaml"))
        assert (sweep / "summary.md").is_file()

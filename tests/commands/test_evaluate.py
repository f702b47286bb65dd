"""``marl-gn evaluate RUN_DIR --video``: videos of evaluation episodes of a trained run."""

import importlib.util

import numpy as np
import pytest
from PIL import Image

from commandline import overridden
from marl_gn.cli import main
from marl_gn.config import load_recipe, save_recipe
from marl_gn.control import train

HAS_FFMPEG = importlib.util.find_spec("imageio_ffmpeg") is not None


def gif_frames_and_duration(path):
    """Frames (after Pillow's merging of repeated frames) and total playing time in ms."""
    with Image.open(path) as gif:
        durations = []
        for t in range(gif.n_frames):
            gif.seek(t)
            durations.append(gif.info["duration"])
        return gif.n_frames, gif.size, sum(durations)


def test_evaluate_writes_a_video_of_the_trained_policy(tiny_overrides, tmp_path, capsys):
    run_dir = tmp_path / "run"
    cfg = load_recipe(
        "quickstart", overridden(tiny_overrides, ["control.total_frames=100", "env.max_steps=5"])
    )
    run_dir.mkdir()
    save_recipe(cfg, run_dir / "recipe.yaml")
    train(cfg, run_dir)

    assert main(["evaluate", str(run_dir), "--video"]) == 0
    out = capsys.readouterr().out.splitlines()
    default = run_dir / "videos" / "eval.gif"
    assert out[-1] == f"video: {default}"
    assert any(line.startswith("eval/normalized_score: ") for line in out)  # metrics as before
    frames, size, duration = gif_frames_and_duration(default)
    assert size == (700, 700) and 1 < frames <= 6
    assert duration == 6 * 100  # one episode: the start and 5 steps, at 10 frames per second

    mp4 = tmp_path / "out" / "eval.mp4"
    args = ["evaluate", str(run_dir), "--video", str(mp4), "--video-episodes", "2", "--fps", "5"]
    if not HAS_FFMPEG:
        assert main(args) == 2
        assert "--video: writing MP4 needs the imageio-ffmpeg package" in capsys.readouterr().err
        return
    assert main(args) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"video: {mp4}"
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(mp4))
    meta = next(reader)
    assert meta["size"] == (700, 700) and meta["fps"] == 5
    frames = [np.frombuffer(f, np.uint8) for f in reader]
    assert len(frames) == 2 * 6


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--video", "eval.webm"], "--video: video file 'eval.webm' must end in .gif or .mp4"),
        (["--video", "--video-episodes", "0"], "--video-episodes: must be at least 1, got 0"),
        (["--video", "--fps", "0"], "--fps: must be positive, got 0.0"),
        (["--fps", "5"], "--fps: needs --video"),
    ],
)
def test_bad_video_arguments_stop_before_any_work(tmp_path, capsys, args, message):
    (tmp_path / "checkpoint.pt").write_bytes(b"")  # never read: the arguments are checked first
    assert main(["evaluate", str(tmp_path), *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "videos").exists()


def test_mp4_without_imageio_ffmpeg_stops_before_any_work(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import raises ImportError
    (tmp_path / "checkpoint.pt").write_bytes(b"")
    assert main(["evaluate", str(tmp_path), "--video", str(tmp_path / "v.mp4")]) == 2
    assert "--video: writing MP4 needs the imageio-ffmpeg package" in capsys.readouterr().err


def test_a_shared_entity_policy_evaluates_at_another_n(tiny_overrides, tmp_path, capsys):
    run_dir = tmp_path / "run"
    entity = ["control.policy_obs=entity", "control.critic_obs=entity", "control.entity.size=8"]
    cfg = load_recipe(
        "quickstart",
        overridden(tiny_overrides, ["control.total_frames=100", "env.max_steps=5", *entity]),
    )
    assert cfg.control.share_params  # the quickstart's, needed at another N
    run_dir.mkdir()
    save_recipe(cfg, run_dir / "recipe.yaml")
    train(cfg, run_dir)
    assert main(["evaluate", str(run_dir), "--episodes", "2", "--num-agents", "5"]) == 0
    out = capsys.readouterr().out
    assert "agents: 5" in out and "eval/normalized_score:" in out


def test_an_evaluation_that_cannot_fit_is_refused_before_the_checkpoint_is_read(
    tiny_overrides, tmp_path, capsys, monkeypatch
):
    """``--num-agents 100000``: one line with the estimate, the memory available and what to
    lower, exit 2, before the checkpoint is read or an environment built; the run is as it was."""
    import marl_gn.control
    from marl_gn.control import builders, memory

    def never(*args, **kwargs):
        raise AssertionError("read or built")

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    save_recipe(load_recipe("quickstart", tiny_overrides), run_dir / "recipe.yaml")
    (run_dir / "checkpoint.pt").write_bytes(b"never read")
    before = {p.name: p.read_bytes() for p in run_dir.iterdir()}
    monkeypatch.setattr(marl_gn.control, "load_checkpoint", never)
    monkeypatch.setattr(builders, "make_env", never)
    monkeypatch.setattr(memory, "available_memory", lambda device: 4 * 2**30)

    assert main(["evaluate", str(run_dir), "--num-agents", "100000", "--episodes", "10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("marl-gn: error: --num-agents: evaluation needs about ")
    assert "10 episodes at a time of 100000 agents observing 600000 numbers each" in err[0]
    assert err[0].endswith("and cpu has 4.0 GiB available; lower --num-agents or --episodes")
    assert {p.name: p.read_bytes() for p in run_dir.iterdir()} == before

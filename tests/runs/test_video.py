"""Writing frames to GIF and MP4, read back with Pillow and ffmpeg."""

import sys

import numpy as np
import pytest
from PIL import Image

from marl_gn.runs.video import check_video_path, write_video

COLOURS = [(255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 255)]


def coloured_frames(h=24, w=40):
    """One frame per colour, with a black square that moves right: no two frames alike."""
    frames = np.zeros((len(COLOURS), h, w, 3), np.uint8)
    for t, colour in enumerate(COLOURS):
        frames[t] = colour
        frames[t, :4, 4 * t : 4 * t + 4] = 0
    return frames


def test_gif_keeps_every_frame_its_size_colours_and_timing(tmp_path):
    frames = coloured_frames()
    path = write_video(list(frames), tmp_path / "sub" / "v.gif", fps=4)
    assert path == tmp_path / "sub" / "v.gif"
    with Image.open(path) as gif:
        assert gif.n_frames == 4 and gif.size == (40, 24)
        for t, colour in enumerate(COLOURS):
            gif.seek(t)
            rgb = np.asarray(gif.convert("RGB"))
            assert tuple(rgb[12, 20]) == colour
            assert tuple(rgb[1, 4 * t + 1]) == (0, 0, 0)
            assert gif.info["duration"] == 250  # 1000 / fps milliseconds
        assert gif.info["loop"] == 0


def test_mp4_keeps_every_frame_and_pads_odd_sizes(tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    frames = coloured_frames(h=23, w=41)
    path = write_video(frames, tmp_path / "v.mp4", fps=5)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    read = [np.frombuffer(f, np.uint8).reshape(24, 42, 3) for f in reader]
    assert meta["size"] == (42, 24) and meta["fps"] == 5
    assert len(read) == 4
    for frame, colour in zip(read, COLOURS, strict=True):  # lossy: close, not equal
        assert np.abs(frame[12, 30].astype(int) - colour).max() < 40


def test_mp4_without_imageio_ffmpeg_names_the_package(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import raises ImportError
    with pytest.raises(ImportError, match="MP4 needs the imageio-ffmpeg package"):
        write_video(coloured_frames(), tmp_path / "v.mp4")
    with pytest.raises(ImportError, match="imageio-ffmpeg"):
        check_video_path("v.mp4")
    assert not (tmp_path / "v.mp4").exists()
    assert check_video_path("v.GIF").name == "v.GIF"  # GIF needs nothing more


@pytest.mark.parametrize(
    ("frames", "path", "message"),
    [
        (coloured_frames(), "v.avi", "must end in .gif or .mp4"),
        ([], "v.gif", "no frames"),
        (coloured_frames().astype(np.float32), "v.gif", "must be uint8 RGB"),
        (coloured_frames()[..., :1], "v.gif", "must be uint8 RGB"),
        ([np.zeros((4, 4, 3), np.uint8), np.zeros((5, 4, 3), np.uint8)], "v.gif", "one size"),
    ],
)
def test_bad_input_is_refused_before_writing(tmp_path, frames, path, message):
    with pytest.raises(ValueError, match=message):
        write_video(frames, tmp_path / path)
    assert not list(tmp_path.iterdir())


def test_fps_must_be_positive(tmp_path):
    with pytest.raises(ValueError, match="fps must be positive"):
        write_video(coloured_frames(), tmp_path / "v.gif", fps=0)

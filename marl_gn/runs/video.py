"""Writing RGB frames to a GIF or MP4 file, headless.

The format follows the file's suffix: ``.gif`` is written with Pillow (always installed), ``.mp4``
(H.264) with the ffmpeg binary that the ``imageio-ffmpeg`` wheel ships (the ``video`` extra:
``pip install marl-gn[video]``). Nothing here opens a window or needs a display.

Example:
    >>> import tempfile
    >>> from pathlib import Path
    >>> import numpy as np
    >>> from PIL import Image
    >>> frames = np.zeros((3, 32, 48, 3), np.uint8)
    >>> frames[1, :, :, 0] = 255  # red
    >>> frames[2, :, :, 2] = 255  # blue
    >>> with tempfile.TemporaryDirectory() as d:
    ...     with Image.open(write_video(frames, Path(d) / "demo.gif", fps=10)) as gif:
    ...         (gif.n_frames, gif.size)
    (3, (48, 32))
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from marl_gn.io import file_in_the_way

VIDEO_SUFFIXES = (".gif", ".mp4")
DEFAULT_FPS = 10  # mpe2's render_fps: one frame per environment step in real time
_MP4_MISSING = (
    "writing MP4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg, or the 'video' "
    "extra of marl-gn); GIF needs nothing more"
)


def check_video_path(path: str | Path) -> Path:
    """Return ``path`` if a video can be written there, before any work is done.

    Args:
        path (str | Path): The file to write; its suffix picks the format.

    Returns:
        Path: ``path``.

    Raises:
        ValueError: The suffix is neither ``.gif`` nor ``.mp4``, or a file stands where a folder
            of the path must be.
        ImportError: ``.mp4`` without the ``imageio-ffmpeg`` package.

    Example:
        >>> check_video_path("eval.webm")
        Traceback (most recent call last):
        ...
        ValueError: video file 'eval.webm' must end in .gif or .mp4
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"video file {str(path)!r} must end in {' or '.join(VIDEO_SUFFIXES)}")
    blocked = file_in_the_way(path)
    if blocked is not None:
        raise ValueError(
            f"{blocked} is a file, where a folder is needed; choose another path, or move the "
            "file away"
        )
    if suffix == ".mp4":
        _ffmpeg()
    return path


def write_video(
    frames: Sequence[np.ndarray] | np.ndarray, path: str | Path, *, fps: float = DEFAULT_FPS
) -> Path:
    """Write RGB frames to ``path`` as a GIF or an MP4, by its suffix.

    The parent folder is created. A GIF stores each frame with a palette of at most 256 colours
    (plenty for the MPE renders) and loops forever; Pillow merges identical consecutive frames
    into one longer frame, so the playing time is kept but the frame count can be lower. An MP4
    is H.264 in ``yuv420p`` (plays in browsers and on W&B); frames of odd width or height are
    padded by one edge row or column, which that pixel format needs.

    Args:
        frames (Sequence[np.ndarray] | np.ndarray): ``uint8`` RGB frames, all of one size.
        path (str | Path): The file to write (``.gif`` or ``.mp4``).
        fps (float, default 10): Frames per second (a GIF stores delays in 1/100 s).

    Returns:
        Path: ``path``.

    Raises:
        ValueError: No frames, frames that are not ``uint8`` ``[H, W, 3]`` of one size, ``fps``
            not positive, or another suffix.
        ImportError: ``.mp4`` without the ``imageio-ffmpeg`` package.

    Shapes:
        - frames: ``[T, H, W, 3]`` (or a list of ``T`` arrays ``[H, W, 3]``)
    """
    path = check_video_path(path)
    video = _stack(frames)
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        _write_gif(video, path, fps)
    else:
        _write_mp4(video, path, fps)
    return path


def _stack(frames: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
    if len(frames) == 0:
        raise ValueError("no frames to write")
    shapes = {np.shape(f) for f in frames}
    if len(shapes) != 1:
        raise ValueError(f"frames must all have one size, got {sorted(shapes)}")
    video = np.stack([np.asarray(f) for f in frames])
    if video.dtype != np.uint8 or video.ndim != 4 or video.shape[-1] != 3:
        raise ValueError(
            f"frames must be uint8 RGB [H, W, 3], got {video.dtype} {tuple(video.shape[1:])}"
        )
    return video


def _write_gif(video: np.ndarray, path: Path, fps: float) -> None:
    from PIL import Image

    first, *rest = (Image.fromarray(f) for f in video)
    first.save(
        path,
        save_all=True,
        append_images=rest,
        duration=max(round(1000 / fps), 10),
        loop=0,
        optimize=False,
    )


def _ffmpeg():
    try:
        import imageio_ffmpeg
    except ImportError as err:
        raise ImportError(_MP4_MISSING) from err
    return imageio_ffmpeg


def _write_mp4(video: np.ndarray, path: Path, fps: float) -> None:
    imageio_ffmpeg = _ffmpeg()
    _, h, w, _ = video.shape
    video = np.pad(video, ((0, 0), (0, h % 2), (0, w % 2), (0, 0)), mode="edge")
    h, w = h + h % 2, w + w % 2
    writer = imageio_ffmpeg.write_frames(
        str(path),
        (w, h),
        fps=fps,
        codec="libx264",
        pix_fmt_out="yuv420p",
        macro_block_size=1,
        ffmpeg_log_level="error",
    )
    writer.send(None)  # start ffmpeg
    try:
        for frame in video:
            writer.send(np.ascontiguousarray(frame))
    finally:
        writer.close()

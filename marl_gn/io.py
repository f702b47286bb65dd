"""File writing that survives a crash or a kill: write a temporary file, fsync, then rename."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from marl_gn.errors import FileFormatError, MissingFileError, first_line


def atomic_save(obj: Any, path: str | Path) -> Path:
    """``torch.save`` to a temporary file in the same folder, then rename: never a torn file.

    A reader sees either the previous file or the new one, whole, even if the process is killed
    while writing.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     path = atomic_save({"x": torch.ones(2)}, f"{d}/a.pt")
        ...     torch.load(path, weights_only=True)["x"]
        tensor([1., 1.])
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def file_in_the_way(path: str | Path) -> Path | None:
    """The file (not a folder) that stands where a folder of ``path``'s parents must be, so that
    ``path`` cannot be written; ``None`` when there is none. Checked before any work is done.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = Path(d, "afile").write_text("x")
        ...     file_in_the_way(Path(d, "afile", "o.png")).name, file_in_the_way(Path(d, "o.png"))
        ('afile', None)
    """
    for folder in Path(path).absolute().parents:
        if folder.exists():
            return None if folder.is_dir() else folder
    return None


def tensor_bytes(obj: Any) -> int:
    """Bytes of the tensors in ``obj`` (nested dicts, lists and tuples): about what
    :func:`atomic_save` writes for it.

    Example:
        >>> tensor_bytes({"a": torch.zeros(10), "b": [torch.zeros(2, dtype=torch.int64), 3]})
        56
    """
    if isinstance(obj, torch.Tensor):
        return obj.numel() * obj.element_size()
    if isinstance(obj, dict):
        return sum(tensor_bytes(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(tensor_bytes(v) for v in obj)
    return 0


def remove_stale_temporaries(path: str | Path) -> list[Path]:
    """Remove the temporary files that :func:`atomic_save` left for ``path`` when its process was
    killed while writing (``.NAME.*.tmp`` beside it).

    Call it only while no other process can be writing ``path`` (a ``marl-gn`` command holds the
    run folder's lock).

    Returns:
        list of Path: The files removed.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = (Path(d) / ".checkpoint.pt.abc123.tmp").write_bytes(b"torn")
        ...     [p.name for p in remove_stale_temporaries(Path(d) / "checkpoint.pt")]
        ['.checkpoint.pt.abc123.tmp']
    """
    path = Path(path)
    stale = sorted(path.parent.glob(f".{path.name}.*.tmp")) if path.parent.is_dir() else []
    for tmp in stale:
        tmp.unlink(missing_ok=True)
    return stale


def load_torch_file(
    path: str | Path,
    *,
    what: str,
    format: str,
    map_location: str | torch.device = "cpu",
    mmap: bool = False,
) -> dict[str, Any]:
    """``torch.load(weights_only=True)`` of a marl_gn file, every way it can be bad one error.

    Args:
        path (str | Path): The file.
        what (str): What it holds, for the messages (``"a training checkpoint"``).
        format (str): The ``"format"`` tag the file must carry (removed from the result).
        map_location (str | torch.device, default "cpu"): Where tensors are loaded.
        mmap (bool, default False): Map the file instead of reading it (tensors load lazily).

    Returns:
        dict: The saved dictionary, without its ``"format"`` entry.

    Raises:
        MissingFileError: No file at ``path`` (or a folder).
        FileFormatError: An empty, truncated or foreign file, or one of another format.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = Path(d, "x.pt").write_bytes(b"")
        ...     load_torch_file(Path(d, "x.pt"), what="a checkpoint", format="f/1")
        Traceback (most recent call last):
        ...
        marl_gn.errors.FileFormatError: ...x.pt: is empty, not a checkpoint
    """
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(path, what)
    if path.stat().st_size == 0:
        raise FileFormatError(path, f"is empty, not {what}")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True, mmap=mmap)
    except Exception as err:  # truncated, random bytes, a pickle of other objects
        raise FileFormatError(
            path, f"is not {what}: it does not load ({first_line(err)})"
        ) from None
    if not isinstance(state, dict) or state.get("format") != format:
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise FileFormatError(path, f"is not {what} (format {format}; this file: {found})")
    state = dict(state)
    state.pop("format")
    return state

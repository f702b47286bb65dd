"""File writing that survives a crash or a kill: write a temporary file, fsync, then rename."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch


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

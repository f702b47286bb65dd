"""One process per run folder: an OS file lock that a second ``marl-gn`` cannot take.

The lock is ``fcntl.flock`` on ``RUN_DIR/.lock``: the operating system releases it when the
process exits, however it exits (a ``kill -9`` included), so a stale lock never blocks a resume.

Example:
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     with RunLock(d):
    ...         try:
    ...             RunLock(d).__enter__()
    ...         except RunInUseError as err:
    ...             print("refused:", "in use by process" in str(err))
    refused: True
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from marl_gn.config import RecipeError

LOCK_FILE = ".lock"


class RunInUseError(RecipeError):
    """Another process holds the run folder (it trains or resumes into it)."""


class RunLock:
    """Hold the lock of ``run_dir`` for the ``with`` block.

    Raises:
        RunInUseError: On entry, when another process holds it (the message names its pid).
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.path = Path(run_dir) / LOCK_FILE
        self._fd: int | None = None

    def __enter__(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise RunInUseError(
                f"is in use by process {holder} (it trains into this folder); wait for it to "
                "finish or stop it, then resume",
                source=str(self.path.parent),
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

"""The expected failures of marl_gn: what the ``marl-gn`` command turns into one line and exit 2.

Every layer may raise these (this module imports nothing of marl_gn). An error of these types is
a problem of the input or of the machine, with a message that names the file or setting and what
to do; any other exception is a bug, and keeps its traceback.

- :class:`MarlGnError`: the base class; the command prints ``marl-gn: error: <message>``.
- :class:`~marl_gn.config.RecipeError` (in ``marl_gn.config``): a bad recipe or override.
- :class:`FileFormatError`: a file that is missing, unreadable or of the wrong kind.
- :class:`ResourceError`: not enough disk or memory, a device that is not there, no network.

Example:
    >>> str(FileFormatError("run/checkpoint.pt", "is empty"))
    'run/checkpoint.pt: is empty'
    >>> isinstance(FileFormatError("x", "is empty"), ValueError)
    True
"""

from __future__ import annotations

import errno
from pathlib import Path


class MarlGnError(Exception):
    """An expected failure, with a one-line message that says what is wrong and what to do."""


class FileFormatError(MarlGnError, ValueError):
    """A file marl_gn reads is unreadable (empty, truncated, random bytes) or of another kind.

    Args:
        path (str | Path): The file.
        problem (str): What is wrong with it, e.g. ``"is empty"``.
    """

    def __init__(self, path: str | Path, problem: str):
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{path}: {problem}")


class MissingFileError(MarlGnError, FileNotFoundError):
    """A file marl_gn needs is not there (or is a folder).

    Args:
        path (str | Path): The file.
        what (str): What it should hold, e.g. ``"a training checkpoint"``.
    """

    def __init__(self, path: str | Path, what: str):
        self.path = Path(path)
        super().__init__(f"{path}: no such file ({what} was expected there)")

    def __str__(self) -> str:  # FileNotFoundError's own str() is "[Errno None] ..." otherwise
        return self.args[0]


class ResourceError(MarlGnError, RuntimeError):
    """The machine cannot do what was asked: disk space, memory, a device, the network."""


OS_PROBLEMS = {
    errno.ENOSPC: "the disk is full",
    errno.EDQUOT: "the disk quota is exhausted",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.EROFS: "the file system is read-only",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.ENAMETOOLONG: "the name is too long",
}
"""The errors of the operating system that are the machine's or the user's, not a bug."""


def os_error(
    err: OSError, action: str | None = None, *, hint: str | None = None
) -> MarlGnError | None:
    """The one-line error for an :class:`OSError` of :data:`OS_PROBLEMS`; ``None`` for others:
    ``<action or file>: <problem>; <what to do>``.

    Args:
        err (OSError): The error raised by the operating system.
        action (str | None): What was being done, e.g. ``"writing the checkpoint"``; ``None``
            names the file instead.
        hint (str | None): What to do, in place of the problem's own advice.

    Example:
        >>> import errno
        >>> str(os_error(OSError(errno.ENOSPC, "No space left", "/r/c.pt"), "writing /r/c.pt"))
        'writing /r/c.pt: the disk is full; free some space, or choose another folder'
        >>> str(os_error(PermissionError(errno.EACCES, "Permission denied", "/ro/x")))
        '/ro/x: permission denied; choose a folder you can write to'
        >>> str(os_error(FileExistsError(errno.EEXIST, "File exists", __file__))).split(": ")[-1]
        'a file is there, where a folder is needed; choose another path, or move the file away'
        >>> os_error(OSError(errno.EIO, "I/O error"), "reading") is None
        True
    """
    problem = OS_PROBLEMS.get(err.errno)
    if err.errno == errno.EEXIST and err.filename and not Path(err.filename).is_dir():
        problem = "a file is there, where a folder is needed"  # mkdir, or a folder below it
    if problem is None:
        return None
    if action is None:
        action, where = str(err.filename or "marl-gn"), ""
    else:
        where = f" ({err.filename})" if err.filename and str(err.filename) not in action else ""
    hint = hint or {
        errno.ENOSPC: "free some space, or choose another folder",
        errno.EDQUOT: "free some space, or choose another folder",
        errno.EACCES: "choose a folder you can write to",
        errno.EPERM: "choose a folder you can write to",
        errno.EROFS: "choose a folder you can write to",
        errno.EEXIST: "choose another path, or move the file away",
    }.get(err.errno, "choose another path")
    error_type = ResourceError if err.errno in (errno.ENOSPC, errno.EDQUOT) else MarlGnError
    return error_type(f"{action}{where}: {problem}; {hint}")


def first_line(err: BaseException) -> str:
    """The first non-empty line of ``err``'s message, or its type name when it has none."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__

"""SIGINT and SIGTERM as one interrupt, for a whole ``marl-gn`` command, that never cuts an import.

A command runs in :func:`interrupt_on_signals` from its first line (before its heavy imports):
either signal raises ``KeyboardInterrupt`` in the main thread, which the command turns into one
line and exit code 130, leaving a resumable run or no run folder (``docs/cli.md``, "Exit codes
and failures"). SIGTERM is what SLURM, submitit and ``kill`` send; without this handler it ends
the process at once, with no message and whatever half-made run folder there is.

A signal that arrives while the main thread imports a module waits for the import to end: an
import cut by ``KeyboardInterrupt`` leaves half-initialised modules behind (numpy's "cannot load
module more than once per process", a ``RecursionError``), which then fail in the clean-up code
with a traceback. A thread looks at the main thread every :data:`RETRY_S` seconds and sends the
signal again once it is out of the import machinery. A block of :func:`deferred_interrupts` (a
run folder being made, or removed) is kept whole the same way, and the interrupt comes at its
end. Once the interrupt is raised, further signals are ignored, so that the clean-up runs to its
end.

After the command, :func:`exit_on_signals` and :func:`ignore_signals_at_teardown` keep a signal
from turning the command's exit code into 130 or 143 while Python shuts down (seconds, with
torch loaded).

This module imports nothing of marl_gn, so that ``marl_gn.cli`` installs it before anything heavy.
The training loop's own handler (:class:`marl_gn.runs.StopOnSignal`, a checkpoint before it
stops) replaces it for the loop and puts it back after.

Example:
    >>> import os, signal
    >>> with interrupt_on_signals() as interrupt:
    ...     try:
    ...         os.kill(os.getpid(), signal.SIGTERM)
    ...         import time; time.sleep(1)  # the handler raises before the sleep ends
    ...     except KeyboardInterrupt:
    ...         print("interrupted by signal", interrupt.signum)
    interrupted by signal 15
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from types import FrameType

EXIT_INTERRUPTED = 130
"""The exit code of an interrupted command (128 + SIGINT), whichever signal it was."""
SIGNALS = (signal.SIGINT, signal.SIGTERM)
RETRY_S = 0.005
"""How often the main thread is looked at while a signal waits for an import to end (seconds)."""
_IMPORT_MACHINERY = frozenset(
    {"<frozen importlib._bootstrap>", "<frozen importlib._bootstrap_external>"}
)
_deferring = 0  # open deferred_interrupts() blocks
_current: Interrupt | None = None  # the handler of the innermost interrupt_on_signals()


def importing(frame: FrameType | None) -> bool:
    """Whether ``frame`` runs inside an import (a module's top-level code, or the finder and
    loader themselves): one of the frames below it is of ``importlib``'s bootstrap.

    Example:
        >>> import sys
        >>> importing(sys._getframe())
        False
    """
    while frame is not None:
        if frame.f_code.co_filename in _IMPORT_MACHINERY:
            return True
        frame = frame.f_back
    return False


class Interrupt:
    """The handler of :func:`interrupt_on_signals`: raise ``KeyboardInterrupt`` once, outside
    imports.

    Attributes:
        signum (int | None): The signal that interrupted (or waits to), ``None`` before any.
        raised (bool): ``KeyboardInterrupt`` was raised; later signals are ignored.
        pending (bool): A signal arrived during an import and waits for its end.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.raised = False
        self.pending = False
        self.active = True
        self._waiting = False
        self._sending = threading.Lock()

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        if self.raised or not self.active:
            return  # already stopping: the clean-up is not cut
        self.signum = signum
        if _deferring or importing(frame):
            self.pending = True
            if not self._waiting:
                self._waiting = True
                threading.Thread(target=self._send_again, daemon=True).start()
            return
        self.pending, self.raised = False, True
        raise KeyboardInterrupt

    def _send_again(self) -> None:
        """Send the signal again (handled in the main thread, as the first one) each time the
        main thread is seen out of every import and deferred block, until it raised."""
        main = threading.main_thread().ident
        while self.active and self.pending:
            time.sleep(RETRY_S)
            with self._sending:  # never after the handlers are put back (close)
                frame = sys._current_frames().get(main)
                out = not (_deferring or importing(frame))
                if out and self.active and self.pending and self.signum is not None:
                    os.kill(os.getpid(), self.signum)
        self._waiting = False

    def close(self) -> None:
        """Ignore signals from now on, and wait for a signal being sent again to be sent."""
        self.active = False
        with self._sending:
            pass


@contextmanager
def interrupt_on_signals() -> Iterator[Interrupt]:
    """Within the block, SIGINT and SIGTERM raise ``KeyboardInterrupt`` in the main thread, never
    inside an import (see the module docstring); the handlers before it are put back after.

    Outside the main thread (where handlers cannot be set) it changes nothing.

    Yields:
        Interrupt: The handler; ``pending`` is true when a signal came during an import that
        the block ended with (the caller treats it as an interrupt).
    """
    global _current
    interrupt = Interrupt()
    if threading.current_thread() is not threading.main_thread():
        yield interrupt
        return
    outer, _current = _current, interrupt
    old: dict[int, object] = {}
    try:
        for sig in SIGNALS:  # (a signal between the two: the first is put back all the same)
            old[sig] = signal.signal(sig, interrupt)
        yield interrupt
    finally:
        interrupt.close()
        for sig, handler in old.items():
            signal.signal(sig, handler)  # (runs a signal still pending: ignored)
        _current = outer


@contextmanager
def deferred_interrupts() -> Iterator[None]:
    """Within :func:`interrupt_on_signals`, a block that a signal does not cut: it raises
    ``KeyboardInterrupt`` when the block ends (making a run folder and taking its lock, so that
    the command's clean-up finds it whole). Elsewhere it changes nothing.

    Example:
        >>> import os, signal
        >>> with interrupt_on_signals():
        ...     try:
        ...         with deferred_interrupts():
        ...             os.kill(os.getpid(), signal.SIGINT)
        ...             print("the block ends")
        ...     except KeyboardInterrupt:
        ...         print("then interrupted")
        the block ends
        then interrupted
    """
    global _deferring
    _deferring += 1
    try:
        yield
    finally:
        _deferring -= 1
        interrupt = _current
        if not _deferring and interrupt is not None and interrupt.pending:
            signal.raise_signal(interrupt.signum)  # handled at once, in this thread


def exit_on_signals(code: int) -> None:
    """After the command has ended: SIGINT and SIGTERM end the process at once with ``code``, its
    exit code, instead of killing it with no message and another code while Python ends its
    threads and runs its exit functions (seconds, with torch loaded). For the process's entry
    point only (see :func:`ignore_signals_at_teardown` for what follows); nothing is left to
    write but the standard streams, which are flushed."""

    def end(signum: int, frame: FrameType | None) -> None:
        for stream in (sys.stdout, sys.stderr):
            with suppress(OSError, ValueError):  # closed, or a pipe whose reader is gone
                stream.flush()
        os._exit(code)

    if threading.current_thread() is threading.main_thread():
        for sig in SIGNALS:
            signal.signal(sig, end)


def ignore_signals_at_teardown() -> None:
    """Ignore SIGINT and SIGTERM once the exit functions have run, in the interpreter's last
    teardown, where no Python handler runs any more (Python puts back the default handlers, which
    would end a process that has done its work with exit code 130 or 143 and no message; it
    keeps ignored ones). Call it at the start of the process's entry point: exit functions run
    last first, so this one runs after those registered later (torch's, W&B's)."""

    def ignore() -> None:
        if threading.current_thread() is threading.main_thread():
            for sig in SIGNALS:
                signal.signal(sig, signal.SIG_IGN)

    atexit.register(ignore)

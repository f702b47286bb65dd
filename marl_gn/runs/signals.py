"""Stopping a long run cleanly on SIGINT/SIGTERM: the loop finishes its step, saves, and stops.

Outside the loop, a command's signals are :mod:`marl_gn.interrupts`' (``KeyboardInterrupt``).
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from marl_gn.interrupts import EXIT_INTERRUPTED

log = logging.getLogger("marl_gn")

__all__ = ["EXIT_INTERRUPTED", "StopOnSignal", "exit_at_once_on_second_signal"]
_exit_at_once = False


@contextmanager
def exit_at_once_on_second_signal() -> Iterator[None]:
    """Within the block, a second SIGINT/SIGTERM ends the process at once (exit code 130, one
    line on stderr) instead of raising ``KeyboardInterrupt`` wherever the program happens to be
    (which may print tracebacks from ``__del__`` methods and threads). ``marl-gn train`` runs in
    it; a checkpoint being written is still finished first, and everything since the last
    checkpoint is lost, as with a kill. Outside it (a notebook) ``KeyboardInterrupt`` stays."""
    global _exit_at_once
    before, _exit_at_once = _exit_at_once, True
    try:
        yield
    finally:
        _exit_at_once = before


def _stop_now() -> None:
    if _exit_at_once:
        sys.stderr.write("marl-gn: interrupted again: stopped at once; the last checkpoint stays\n")
        sys.stderr.flush()
        os._exit(EXIT_INTERRUPTED)
    raise KeyboardInterrupt


class StopOnSignal:
    """SIGINT/SIGTERM set :attr:`requested` (a loop then saves and stops); a second one interrupts,
    except while a checkpoint is written (:meth:`protect`): then it interrupts when the write ends.

    Used as a context manager around a training loop; outside the main thread (where handlers
    cannot be set) it does nothing. Within ``marl-gn`` the handlers it replaces, and puts back,
    are :func:`marl_gn.interrupts.interrupt_on_signals`'s (the same for both signals).

    Example:
        >>> import os, signal
        >>> with StopOnSignal() as stop:
        ...     try:
        ...         with stop.protect():  # a checkpoint write
        ...             os.kill(os.getpid(), signal.SIGINT)
        ...             os.kill(os.getpid(), signal.SIGINT)
        ...             print("written, requested:", stop.requested)
        ...     except KeyboardInterrupt:
        ...         print("then interrupted")
        written, requested: True
        then interrupted
    """

    def __init__(self) -> None:
        self.requested = False
        self._protected = False
        self._deferred = False
        self._old: dict[int, object] = {}

    def _handle(self, signum, frame) -> None:
        if self.requested:
            if not self._protected:
                _stop_now()
            self._deferred = True
            log.warning("signal %d: stopping as soon as the checkpoint is written", signum)
            return
        self.requested = True
        log.warning("signal %d: writing a checkpoint, then stopping", signum)

    @contextmanager
    def protect(self) -> Iterator[None]:
        """A block that a second signal does not cut (a checkpoint write): the interruption comes
        when it ends."""
        self._protected = True
        try:
            yield
        finally:
            self._protected = False
        if self._deferred:
            _stop_now()

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is not threading.main_thread():
            return self  # signal handlers can only be set in the main thread
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def release(self) -> None:
        """Put the handlers from before back now (a loop's last checkpoint is written: what
        follows may be interrupted); :attr:`requested` stays. ``__exit__`` calls it too."""
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old = {}

    def __exit__(self, *exc) -> None:
        self.release()

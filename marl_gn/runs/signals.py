"""Stopping a long run cleanly on SIGINT/SIGTERM: the loop finishes its step, saves, and stops."""

from __future__ import annotations

import logging
import signal
import threading

log = logging.getLogger("marl_gn")


class StopOnSignal:
    """SIGINT/SIGTERM set :attr:`requested` (a loop then saves and stops); a second one interrupts.

    Used as a context manager around a training loop; outside the main thread (where handlers
    cannot be set) it does nothing.
    """

    def __init__(self) -> None:
        self.requested = False
        self._old: dict[int, object] = {}

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        log.warning("signal %d: writing a checkpoint, then stopping", signum)

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is not threading.main_thread():
            return self  # signal handlers can only be set in the main thread
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)

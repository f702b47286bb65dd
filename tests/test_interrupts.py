"""SIGINT and SIGTERM as one interrupt that never cuts an import (``marl_gn.interrupts``)."""

import os
import signal
import sys
import time

import pytest

from marl_gn.interrupts import deferred_interrupts, interrupt_on_signals


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_inside_an_import_waits_for_its_end(tmp_path, monkeypatch, sig):
    """The module sends the signal from its own body: the import still ends whole, and the
    interrupt comes once it is over (a half-made module is what broke numpy's and torch's)."""
    name = f"module_that_signals_{sig.name.lower()}"
    (tmp_path / f"{name}.py").write_text(
        "import os, signal\n"
        f"os.kill(os.getpid(), {int(sig)})\n"
        "STEPS = [sum(range(1000)) for _ in range(2000)]  # more of the module's body\n"
        "WHOLE = True\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    imported = False
    with interrupt_on_signals() as interrupt:
        try:
            __import__(name)
            imported = True
            time.sleep(5)  # the signal is sent again once the import is over
        except KeyboardInterrupt:
            pass
        else:
            pytest.fail("no interrupt after the import")
    assert imported and sys.modules[name].WHOLE and interrupt.signum == sig
    assert {s: signal.getsignal(s) for s in before} == before  # put back
    sys.modules.pop(name)


def test_once_raised_further_signals_do_not_cut_the_clean_up():
    cleaned = False
    with interrupt_on_signals():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except KeyboardInterrupt:
            os.kill(os.getpid(), signal.SIGINT)  # a second Ctrl-C while stopping
            time.sleep(0.01)
            cleaned = True
    assert cleaned


def test_a_deferred_block_ends_whole_then_interrupts():
    done = []
    with interrupt_on_signals(), pytest.raises(KeyboardInterrupt):
        with deferred_interrupts():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
            done.append("block")
        done.append("after")  # never: the interrupt comes as the block ends
    assert done == ["block"]

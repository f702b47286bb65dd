"""The ``marl-gn`` command.

Subcommands live in :mod:`marl_gn.commands`, one module each, and exist only once they work;
``marl-gn --help`` lists them. Expected failures (:mod:`marl_gn.errors`: a bad recipe or file,
not enough disk or memory, a device that is not there, a path that cannot be written) print one
line and exit with code 2 (add ``--debug`` for the traceback); SIGINT and SIGTERM, from the first
line of :func:`main` on, print one line and exit with code 130 (:mod:`marl_gn.interrupts`);
``docs/cli.md`` lists the exit codes.
"""

from __future__ import annotations

import argparse
import logging
import sys
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

from marl_gn import __version__
from marl_gn.commands.common import PlainParser, plain
from marl_gn.errors import MarlGnError, os_error
from marl_gn.interrupts import (
    EXIT_INTERRUPTED,
    Interrupt,
    deferred_interrupts,
    exit_on_signals,
    ignore_signals_at_teardown,
    interrupt_on_signals,
)

EXIT_USAGE = 2


def commands() -> tuple[ModuleType, ...]:
    """The subcommand modules, in the order ``marl-gn --help`` lists them (imported on the first
    call: :func:`main` sets its signal handlers first)."""
    from marl_gn.commands import (
        dashboard,
        evaluate,
        export,
        plot,
        predict,
        recipes,
        show,
        sweep,
        train,
    )

    return (show, recipes, predict, train, evaluate, export, sweep, plot, dashboard)


def build_parser() -> PlainParser:
    """The argument parser of ``marl-gn``: one subparser per module of :func:`commands`."""
    parser = PlainParser(
        prog="marl-gn",
        description="Multi-agent reinforcement learning with Graph Networks (TorchRL).",
    )
    parser.add_argument("--version", action="version", version=f"marl-gn {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", parser_class=PlainParser
    )
    parser.commands = {}
    for module in commands():
        p = sub.add_parser(
            module.NAME,
            help=plain(module.HELP),
            description=plain(module.__doc__),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(p)
        p.set_defaults(func=module.run)
        parser.commands[module.NAME] = p
    return parser


_PACKAGE = Path(__file__).resolve().parent


@contextmanager
def third_party_warnings_to_log() -> Iterator[None]:
    """Keep the warnings of other packages (``torch.jit.script`` deprecated, raised while torchrl
    imports) off stderr, where the command's own lines and errors go: they are written to the
    run's ``log.txt`` when one is open, else dropped. marl_gn's own warnings are shown as usual;
    ``--debug`` shows them all."""
    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if Path(filename).resolve().is_relative_to(_PACKAGE):
            shown(message, category, filename, lineno, file, line)
            return
        text = f"{Path(filename).name}:{lineno}: {category.__name__}: {message}"
        log = logging.getLogger("marl_gn")
        record = log.makeRecord(log.name, logging.WARNING, filename, lineno, text, None, None)
        for handler in log.handlers:
            if isinstance(handler, logging.FileHandler):
                handler.handle(record)

    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = shown


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``marl-gn`` console script; returns the exit code.

    Without ``argv`` (the process's entry point: ``sys.argv``), a signal after the command has
    ended exits at once with its code, or is ignored in the interpreter's last teardown
    (:mod:`marl_gn.interrupts`: ``exit_on_signals``, ``ignore_signals_at_teardown``).
    """
    if argv is None:
        ignore_signals_at_teardown()
    code = _main(argv)
    if argv is None:
        exit_on_signals(code)
    return code


def _main(argv: Sequence[str] | None) -> int:
    try:
        with interrupt_on_signals() as interrupt:  # before any import of the commands
            try:
                code = _run(argv, interrupt)
                if interrupt.pending:  # the signal came in an import the command ended with
                    raise KeyboardInterrupt
                return code
            except KeyboardInterrupt as err:
                interrupt.raised = True  # a signal now does not cut the message
                return _interrupted(err)
    except KeyboardInterrupt as err:  # as the handlers were set or put back
        return _interrupted(err)


def _interrupted(err: KeyboardInterrupt) -> int:
    detail = f"; {err}" if str(err) else ""
    print(f"marl-gn: interrupted{detail}", file=sys.stderr)
    return EXIT_INTERRUPTED


def _run(argv: Sequence[str] | None, interrupt: Interrupt) -> int:
    with deferred_interrupts():  # argparse's own clean-up is not safe from an interrupt
        args = build_parser().parse_args(argv)
    try:
        if args.debug:
            return args.func(args)
        with third_party_warnings_to_log():
            return args.func(args)
    except Exception as err:
        if not args.debug and (interrupt.pending or _while_interrupted(err)):
            raise KeyboardInterrupt from None  # the signal came first: it is the outcome
        if not isinstance(err, (MarlGnError, OSError)):
            raise
        error = err if isinstance(err, MarlGnError) else os_error(err)
        if args.debug or error is None:  # an OSError that is not the machine's or the user's
            raise
        print(f"marl-gn: error: {error}", file=sys.stderr)
        return EXIT_USAGE


def _while_interrupted(err: BaseException) -> bool:
    """Whether ``err`` was raised while a ``KeyboardInterrupt`` unwound: a clean-up that the
    interrupt left in a state it does not expect (the interrupt is the outcome, not the error)."""
    seen: set[int] = set()
    cause: BaseException | None = err
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return True
        seen.add(id(cause))
        cause = cause.__context__
    return False


if __name__ == "__main__":
    sys.exit(main())

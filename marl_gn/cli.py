"""The ``marl-gn`` command.

Subcommands live in :mod:`marl_gn.commands`, one module each, and exist only once they work;
``marl-gn --help`` lists them. Expected failures (:mod:`marl_gn.errors`: a bad recipe or file,
not enough disk or memory, a device that is not there, a path that cannot be written) print one
line and exit with code 2 (add ``--debug`` for the traceback); ``docs/cli.md`` lists the exit codes.
"""

from __future__ import annotations

import argparse
import logging
import sys
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from marl_gn import __version__
from marl_gn.commands import dashboard, evaluate, plot, predict, recipes, show, sweep, train
from marl_gn.errors import MarlGnError, os_error

COMMANDS = (show, recipes, predict, train, evaluate, sweep, plot, dashboard)
"""The subcommand modules, in the order ``marl-gn --help`` lists them."""
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``marl-gn``: one subparser per module of :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(
        prog="marl-gn",
        description="Multi-agent reinforcement learning with Graph Networks (TorchRL).",
    )
    parser.add_argument("--version", action="version", version=f"marl-gn {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in COMMANDS:
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.__doc__)
        module.add_arguments(p)
        p.set_defaults(func=module.run)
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
    """Entry point of the ``marl-gn`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        if args.debug:
            return args.func(args)
        with third_party_warnings_to_log():
            return args.func(args)
    except (MarlGnError, OSError) as err:
        error = err if isinstance(err, MarlGnError) else os_error(err)
        if args.debug or error is None:  # an OSError that is not the machine's or the user's
            raise
        print(f"marl-gn: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("marl-gn: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())

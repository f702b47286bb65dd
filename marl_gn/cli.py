"""The ``marl-gn`` command.

Subcommands live in :mod:`marl_gn.commands`, one module each, and exist only once they work;
``marl-gn --help`` lists them. Expected failures (:mod:`marl_gn.errors`: a bad recipe or file,
not enough disk or memory, a device that is not there, a path that cannot be written) print one
line and exit with code 2 (add ``--debug`` for the traceback); ``docs/cli.md`` lists the exit codes.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``marl-gn`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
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

"""Subcommands of ``marl-gn``, one module each.

A command module defines ``NAME`` and ``HELP`` (str), ``add_arguments(parser)`` and
``run(args) -> int``; :func:`marl_gn.cli.commands` lists the modules in the order ``--help``
shows them. A command is listed only once it works. Modules import their heavy dependencies
inside ``run`` so that ``marl-gn --help`` and recipe errors stay fast.
"""

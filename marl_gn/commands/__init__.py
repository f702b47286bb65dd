"""Subcommands of ``marl-gn``, one module each.

A command module defines ``NAME`` and ``HELP`` (str), ``add_arguments(parser)`` and
``run(args) -> int``; :data:`COMMAND_MODULES` lists the modules in the order ``--help`` shows them.
A command is listed only once it works. Modules import their heavy dependencies inside ``run`` so
that ``marl-gn --help`` and recipe errors stay fast.
"""

COMMAND_MODULES = (
    "marl_gn.commands.show",
    "marl_gn.commands.recipes",
    "marl_gn.commands.predict",
    "marl_gn.commands.train",
    "marl_gn.commands.evaluate",
    "marl_gn.commands.sweep",
    "marl_gn.commands.plot",
)

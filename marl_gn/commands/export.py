"""``marl-gn export RUN_DIR OUT``: write a training run's policy as one file.

The file holds the run's recipe and the policy's weights (actors and GN embedding; no critics,
optimizers or replay buffer), a few kB to a few MB. ``marl_gn.load_policy(OUT)`` reads it back as
a TensorDict module for a plain TorchRL rollout, at the run's N or another its inputs allow;
``marl_gn.policy_env(OUT)`` builds an environment of its task (examples/run_exported_policy.py).
"""

from __future__ import annotations

import argparse

NAME = "export"
HELP = "write a training run's policy as one file (marl_gn.load_policy reads it)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", metavar="RUN_DIR", help="folder of a `marl-gn train` run")
    parser.add_argument("out", metavar="OUT", help="the policy file to write, e.g. policy.pt")


def run(args: argparse.Namespace) -> int:
    from marl_gn.control.export import export_policy

    path = export_policy(args.run_dir, args.out)
    print(f"policy: {path} ({path.stat().st_size / 1e3:.1f} kB)")
    return 0

"""Random and greedy reference returns on simple_spread, both backends.

Mean per-agent episode return (25 steps; mpe2 with local_ratio 0.5), the two ends of the
normalized score ``(R - R_random) / (R_greedy - R_random)``. Returns are in each backend's own
reward units (VMAS's simple_spread reward is not mpe2's, see docs/envs.md).

Usage:
    python benchmarks/reference_returns.py --episodes 64 --ns 3 10
"""

from __future__ import annotations

import argparse
import importlib.util

import torch

from marl_gn.envs import GreedySpreadPolicy, RandomPolicy, make_env, mean_episode_return


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=64, help="episodes per cell")
    parser.add_argument("--ns", type=int, nargs="+", default=[3, 10])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    backends = ["pettingzoo"] + (["vmas"] if importlib.util.find_spec("vmas") else [])
    print(f"{'backend':<11} {'N':>3} {'random':>10} {'greedy':>10}   (mean per-agent return)")
    for backend in backends:
        for n in args.ns:
            num_envs = 16 if backend == "pettingzoo" else args.episodes
            extra = {"local_ratio": 0.5} if backend == "pettingzoo" else {}
            env = make_env(
                "simple_spread",
                num_agents=n,
                backend=backend,
                num_envs=num_envs,
                max_steps=25,
                seed=args.seed,
                **extra,
            )
            reps = max(args.episodes // num_envs, 1)
            torch.manual_seed(args.seed)
            rand = mean_episode_return(env, RandomPolicy(env.action_spec), reps)
            greedy = mean_episode_return(env, GreedySpreadPolicy.for_env(env), reps)
            print(f"{backend:<11} {n:>3} {rand:>10.2f} {greedy:>10.2f}")


if __name__ == "__main__":
    main()

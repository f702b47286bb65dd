"""Reference returns on simple_spread, every backend, with 95% intervals, and the scores of the
decentralized scripted policies.

Mean per-agent episode return (25 steps; mpe2 and torch with local_ratio 0.5) of the random and
greedy policies, the two ends of the normalized score ``(R - R_random) / (R_greedy - R_random)``,
and of the scripted ``nearest_landmark`` and ``unclaimed_landmark`` policies
(``marl_gn.envs.SCRIPTED_REFERENCES``), with a 95% interval over the episodes (mean +- 1.96
standard errors); then the normalized scores of the scripted two, all on the same episodes.
Returns are in each backend's own reward units (VMAS's simple_spread reward is not mpe2's, see
docs/envs.md); the torch backend has mpe2's, so its references should agree with the pettingzoo
ones within the intervals (``--check``).

Usage:
    python benchmarks/reference_returns.py --episodes 256 --ns 3 10 --check
    python benchmarks/reference_returns.py --episodes 100 --ns 3 6 10
"""

from __future__ import annotations

import argparse
import importlib.util
import math

import torch

from marl_gn import keys
from marl_gn.envs import (
    SCRIPTED_REFERENCES,
    GreedySpreadPolicy,
    RandomPolicy,
    make_env,
    normalized_score,
)


def episode_returns(env, policy, episodes: int) -> torch.Tensor:
    """Per-episode returns (mean over agents) of ``episodes`` full episodes."""
    out = []
    while sum(len(x) for x in out) < episodes:
        td = env.rollout(env.max_steps, policy, break_when_any_done=False)
        out.append(
            td[..., -1].get(keys.NEXT).get((keys.AGENTS, keys.EPISODE_REWARD)).mean((-2, -1))
        )
    return torch.cat(out)[:episodes].double()


def interval(x: torch.Tensor) -> tuple[float, float]:
    """Mean and the half-width of its 95% interval."""
    return float(x.mean()), 1.96 * float(x.std()) / math.sqrt(len(x))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=256, help="episodes per cell")
    parser.add_argument("--ns", type=int, nargs="+", default=[3, 6, 10])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--check", action="store_true", help="torch within pettingzoo's 95% CI")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    backends = ["pettingzoo", "torch"] + (["vmas"] if importlib.util.find_spec("vmas") else [])
    names = list(SCRIPTED_REFERENCES)
    columns = " ".join(f"{c:>18}" for c in ["random", "greedy", *names])
    scores = " ".join(f"{'score ' + c:>24}" for c in names)
    print(f"{'backend':<11} {'N':>3} {columns} {scores}   (mean per-agent return, 95% CI)")
    results = {}
    for backend in backends:
        for n in args.ns:
            num_envs = 16 if backend == "pettingzoo" else args.episodes
            extra = {"local_ratio": 0.5} if backend != "vmas" else {}
            env = make_env(
                "simple_spread",
                num_agents=n,
                backend=backend,
                num_envs=num_envs,
                max_steps=25,
                seed=args.seed,
                **extra,
            )
            torch.manual_seed(args.seed)
            rand = interval(episode_returns(env, RandomPolicy(env.action_spec), args.episodes))
            greedy = interval(episode_returns(env, GreedySpreadPolicy.for_env(env), args.episodes))
            results[backend, n] = rand, greedy
            scripted = [
                interval(episode_returns(env, SCRIPTED_REFERENCES[c].for_env(env), args.episodes))
                for c in names
            ]
            cells = " ".join(f"{m:>11.2f} +- {h:<4.2f}" for m, h in (rand, greedy, *scripted))
            score = " ".join(
                f"{normalized_score(m, rand[0], greedy[0]):>24.3f}" for m, _ in scripted
            )
            print(f"{backend:<11} {n:>3} {cells} {score}", flush=True)
    if args.check:
        for n in args.ns:
            for k, name in enumerate(("random", "greedy")):
                (m1, h1), (m2, h2) = results["pettingzoo", n][k], results["torch", n][k]
                ok = abs(m1 - m2) <= math.hypot(h1, h2)
                print(f"N={n} {name}: torch - pettingzoo = {m2 - m1:+.2f} "
                      f"(95% CI of the difference +-{math.hypot(h1, h2):.2f}): "
                      f"{'agree' if ok else 'DIFFER'}")  # fmt: skip


if __name__ == "__main__":
    main()

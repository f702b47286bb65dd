"""Random and greedy reference returns on simple_spread, every backend, with 95% intervals.

Mean per-agent episode return (25 steps; mpe2 and torch with local_ratio 0.5), the two ends of
the normalized score ``(R - R_random) / (R_greedy - R_random)``, with a 95% interval over the
episodes (mean +- 1.96 standard errors), and two measures of crowding: the other agents each
agent touches at the start, and the fraction of landmarks the greedy policy covers at the end.
Returns are in each backend's own reward units (VMAS's simple_spread reward is not mpe2's, see
docs/envs.md); the torch backend has mpe2's, so its references should agree with the pettingzoo
ones within the intervals (``--check``).
The scripted ``nearest_landmark`` and ``unclaimed_landmark`` policies
(``marl_gn.envs.SCRIPTED_REFERENCES``) run on the same episodes, with their returns and normalized
scores. ``--constant-density`` adds rows for the torch backend's ``constant_density=True`` (the
world scaled by ``sqrt(N / 3)``, docs/envs.md), the only backend that takes it.

Usage:
    python benchmarks/reference_returns.py --episodes 256 --ns 3 10 --check
    python benchmarks/reference_returns.py --episodes 100 --ns 3 6 10
    python benchmarks/reference_returns.py --episodes 256 --ns 3 10 30 --backends torch \
        --constant-density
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


def episode_stats(env, policy, episodes: int) -> dict[str, torch.Tensor]:
    """Per episode of ``episodes`` full ones: the return (mean over agents), the other agents
    each agent touches at the start (mean over agents) and the fraction of landmarks covered
    (nearest agent within 0.1) at the last step."""
    out = {"return": [], "touching_start": [], "covered_final": []}
    while sum(len(x) for x in out["return"]) < episodes:
        td = env.rollout(env.max_steps, policy, break_when_any_done=False)
        last, n = td[..., -1].get(keys.NEXT), td.get((keys.AGENTS, keys.NODE_STATE)).shape[-2]
        out["return"].append(last.get((keys.AGENTS, keys.EPISODE_REWARD)).mean((-2, -1)))
        out["touching_start"].append(td[..., 0].get((keys.METRICS, "collisions")) * 2 / n)
        out["covered_final"].append(last.get((keys.METRICS, "landmarks_covered")) / n)
    return {k: torch.cat(v)[:episodes].double() for k, v in out.items()}


def interval(x: torch.Tensor) -> tuple[float, float]:
    """Mean and the half-width of its 95% interval."""
    return float(x.mean()), 1.96 * float(x.std()) / math.sqrt(len(x))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=256, help="episodes per cell")
    parser.add_argument("--ns", type=int, nargs="+", default=[3, 10])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--check", action="store_true", help="torch within pettingzoo's 95% CI")
    parser.add_argument("--backends", nargs="+", help="default: pettingzoo, torch, vmas")
    parser.add_argument(
        "--constant-density", action="store_true", help="also torch with constant_density=True"
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    backends = args.backends or (
        ["pettingzoo", "torch"] + (["vmas"] if importlib.util.find_spec("vmas") else [])
    )
    rows = [(b, {}) for b in backends]
    if args.constant_density:
        rows.append(("torch", {"constant_density": True}))
    names = list(SCRIPTED_REFERENCES)
    columns = " ".join(f"{c:>18}" for c in ["random", "greedy", *names])
    scores = " ".join(f"{'score ' + c:>24}" for c in names)
    print("mean per-agent return, 95% CI; score: normalized; touching: other agents each agent")
    print("touches at the start; covered: fraction of landmarks greedy covers at the end")
    print(f"{'backend':<28} {'N':>3} {columns} {scores} {'touching':>8} {'covered':>7}")
    results = {}
    for backend, option in rows:
        for n in args.ns:
            num_envs = 16 if backend == "pettingzoo" else args.episodes
            extra = {"local_ratio": 0.5, **option} if backend != "vmas" else {}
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
            rand = episode_stats(env, RandomPolicy(env.action_spec), args.episodes)
            greedy = episode_stats(env, GreedySpreadPolicy.for_env(env), args.episodes)
            name = backend + "".join(f" {k}={v}" for k, v in option.items())
            results[name, n] = interval(rand["return"]), interval(greedy["return"])
            scripted = [
                interval(
                    episode_stats(env, SCRIPTED_REFERENCES[c].for_env(env), args.episodes)["return"]
                )
                for c in names
            ]
            (r, _), (g, _) = results[name, n]
            cells = " ".join(f"{m:>11.2f} +- {h:<4.2f}" for m, h in (*results[name, n], *scripted))
            score = " ".join(f"{normalized_score(m, r, g):>24.3f}" for m, _ in scripted)
            crowd = float(rand["touching_start"].mean()), float(greedy["covered_final"].mean())
            print(
                f"{name:<28} {n:>3} {cells} {score} {crowd[0]:>8.2f} {crowd[1]:>7.2f}", flush=True
            )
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

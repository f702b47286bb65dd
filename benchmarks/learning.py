"""Learning comparison: DDPG vs MADDPG vs GN-MADDPG on Cooperative Navigation (simple_spread).

Trains each algorithm with the same recipe and budget (default: the quickstart's schedule with
``control.algorithm`` switched, so only the critic view differs) for several seeds, and writes one
CSV row per evaluation: algorithm, N, seed, frames, wall-clock seconds, mean per-agent return,
normalized score ``(R - R_random) / (R_greedy - R_random)``, collisions and distance. A summary of
the final evaluations (mean and spread over seeds) is printed at the end.

Usage:
    python benchmarks/learning.py --num-agents 3 --seeds 0 1 --frames 60000 \\
        --out benchmarks/results/learning_n3.csv
    python benchmarks/learning.py --num-agents 10 --seeds 0 --frames 30000 control.eval.episodes=10
"""

from __future__ import annotations

import argparse
import csv
import statistics
import tempfile
import time
from pathlib import Path

from marl_gn.config import load_recipe
from marl_gn.control import train
from marl_gn.runs import read_metrics

COLUMNS = (
    "algorithm",
    "num_agents",
    "seed",
    "frames",
    "wall_s",
    "return",
    "normalized_score",
    "collisions",
    "min_dist_sum",
    "landmarks_covered_final",
)
METRICS = {
    "return": "eval/return",
    "normalized_score": "eval/normalized_score",
    "collisions": "eval/collisions",
    "min_dist_sum": "eval/min_dist_sum",
    "landmarks_covered_final": "eval/landmarks_covered_final",
}


def run_one(recipe: str, algorithm: str, n: int, seed: int, frames: int, overrides, root: Path):
    """Train one (algorithm, seed) and return its evaluation rows."""
    cfg = load_recipe(
        recipe,
        [
            f"control.algorithm={algorithm}",
            f"env.num_agents={n}",
            f"seed={seed}",
            f"control.total_frames={frames}",
            "logger.console=false",
            *overrides,
        ],
    )
    run_dir = root / f"{algorithm}_n{n}_s{seed}"
    start = time.perf_counter()
    train(cfg, run_dir)
    print(f"{algorithm} N={n} seed={seed}: {time.perf_counter() - start:.0f} s", flush=True)
    metrics = read_metrics(run_dir)
    wall = dict(metrics["time/elapsed_s"])
    rows = []
    for step, _ in metrics["eval/return"]:
        row = {"algorithm": algorithm, "num_agents": n, "seed": seed, "frames": step}
        row["wall_s"] = round(wall[step], 2)
        for column, name in METRICS.items():
            row[column] = dict(metrics.get(name, [])).get(step, float("nan"))
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="spread_paper")
    parser.add_argument("--algorithms", nargs="+", default=["ddpg", "maddpg", "gn_maddpg"])
    parser.add_argument("--num-agents", type=int, default=3)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--frames", type=int, default=60_000)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/learning.csv"))
    parser.add_argument("--runs", type=Path, default=None, help="keep the run folders here")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE")
    args = parser.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = args.runs or Path(tmp)
        for seed in args.seeds:
            for algorithm in args.algorithms:
                rows += run_one(
                    args.recipe, algorithm, args.num_agents, seed, args.frames, args.overrides, root
                )
                with args.out.open("w", newline="") as f:  # rewritten after every run
                    writer = csv.DictWriter(f, fieldnames=COLUMNS)
                    writer.writeheader()
                    writer.writerows(rows)
    print(f"\nwrote {args.out}")
    print(f"final evaluation, N={args.num_agents}, {args.frames} frames, seeds {args.seeds}:")
    print(
        f"{'algorithm':<10} {'score':>14} {'return':>14} {'collisions':>11} {'dist':>7} "
        f"{'wall_s':>7}"
    )
    for algorithm in args.algorithms:
        final = [r for r in rows if r["algorithm"] == algorithm and r["frames"] == args.frames]

        def stat(column, final=final):
            values = [r[column] for r in final]
            spread = statistics.pstdev(values) if len(values) > 1 else 0.0
            return statistics.mean(values), spread

        score, ret, col, dist, wall = (
            stat(c) for c in ("normalized_score", "return", "collisions", "min_dist_sum", "wall_s")
        )
        print(
            f"{algorithm:<10} {score[0]:>7.3f}±{score[1]:<6.3f} {ret[0]:>7.2f}±{ret[1]:<6.2f} "
            f"{col[0]:>11.2f} {dist[0]:>7.3f} {wall[0]:>7.0f}"
        )


if __name__ == "__main__":
    main()

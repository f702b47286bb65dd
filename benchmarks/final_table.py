"""The final-evaluation table of docs/results.md: mean [95% bootstrap interval] over seeds.

Each row is a label and the run folders of its seeds (``LABEL=DIR[,DIR...]``, a glob allowed);
each column the last logged value of an ``eval/*`` metric. A run that stopped early (a non-finite
loss) is counted in ``seeds`` but left out of the statistics, and said so.

Usage:
    python benchmarks/final_table.py "ddpg=runs/results/fig6_pipeline/ddpg/seed*" \\
        "maddpg=runs/results/fig6_pipeline/maddpg/seed*" --frames 150000
"""

from __future__ import annotations

import argparse
import glob
from pathlib import Path

import numpy as np

from marl_gn.analysis.stats import bootstrap_ci
from marl_gn.runs import read_metrics

METRICS = (
    ("eval/normalized_score", "normalized score", 3),
    ("eval/return", "return", 1),
    ("eval/collisions", "collisions / episode", 2),
    ("eval/min_dist_sum", "min_dist_sum", 2),
    ("eval/landmarks_covered_final", "landmarks covered at the end", 2),
)


def final(run: Path, metric: str, frames: int | None) -> float | None:
    values = read_metrics(run).get(metric, [])
    if not values or (frames is not None and values[-1][0] < frames):
        return None
    return values[-1][1]


def cell(values: list[float], digits: int) -> str:
    if not values:
        return ""
    mean, low, high = (float(np.asarray(x).reshape(-1)[0]) for x in bootstrap_ci(values))
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rows", nargs="+", metavar="LABEL=DIRS")
    parser.add_argument("--frames", type=int, default=None, help="a finished run's last step")
    args = parser.parse_args()
    head = ["row", "seeds", *(name for _, name, _ in METRICS)]
    print("| " + " | ".join(head) + " |")
    print("|" + " --- |" * len(head))
    for row in args.rows:
        label, _, spec = row.partition("=")
        runs = sorted(Path(p) for part in spec.split(",") for p in glob.glob(part))
        done = [r for r in runs if final(r, METRICS[0][0], args.frames) is not None]
        seeds = f"{len(done)}" if len(done) == len(runs) else f"{len(done)} of {len(runs)}"
        cells = [
            cell([v for r in done if (v := final(r, m, args.frames)) is not None], d)
            for m, _, d in METRICS
        ]
        print("| " + " | ".join([label, seeds, *cells]) + " |")


if __name__ == "__main__":
    main()

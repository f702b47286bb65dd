"""The headline results table of README.md and docs/results.md, generated from the run data.

Every cell is read from ``docs/results/data/tuning/STUDY/CELL/seedK/metrics.csv`` (what
``benchmarks/tuning_study.py collect`` copies): the 100-episode final evaluation's normalized
score (``final/normalized_score``), mean and 95% percentile-bootstrap interval over the seeds
found, and the scripted rules' scores on the same episodes (``final/reference/...``). The table
sits in each page between ``<!-- results-table -->`` and ``<!-- /results-table -->``;
``--write`` replaces it there, and ``tests/test_results_table.py`` fails when a page's table is
not the one the data give, so a quoted figure cannot go stale.

Usage:
    python benchmarks/results_table.py            # print the table
    python benchmarks/results_table.py --write    # update README.md and docs/results.md
    python benchmarks/results_table.py --figure docs/results/scaling/score_vs_n.png
"""

from __future__ import annotations

import argparse
import csv
import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "results" / "data" / "tuning"
PAGES = (ROOT / "README.md", ROOT / "docs" / "results.md")
START, END = "<!-- results-table -->", "<!-- /results-table -->"
ALGORITHMS = {"gn_maddpg": "GN-MADDPG", "maddpg": "MADDPG", "ddpg": "DDPG"}
ROWS = (  # (row label, the study whose cells hold the runs, its budget)
    ("3", "n3_quick", "100k"),
    ("6", "n6_local_critic", "100k"),
    ("10", "n10_local_critic", "150k"),
    ("30 (constant density)", "n30_long", "100k"),
    ("30, curriculum 3 -> 6 -> 10 -> 30", "n30_curriculum", "100k + 50k + 75k + 50k"),
)
RULES = {"nearest_landmark": "nearest landmark", "unclaimed_landmark": "unclaimed landmark"}


def final(run: Path) -> dict[str, float]:
    """The run's final-evaluation metrics (``final/...`` at the last step they were logged)."""
    out: dict[str, float] = {}
    with (run / "metrics.csv").open() as f:
        for row in csv.DictReader(f):
            if row["metric"].startswith("final/"):
                out[row["metric"]] = float(row["value"])
    return out


def cell(study: str, algorithm: str) -> list[dict[str, float]]:
    """The final metrics of every finished seed of ``study``'s ``algorithm`` cell."""
    runs = sorted((DATA / study / algorithm).glob("seed*/metrics.csv"))
    found = [final(r.parent) for r in runs]
    return [f for f in found if "final/normalized_score" in f]


def interval(values: list[float]) -> str:
    """``mean [low, high] (n)``: the 95% percentile-bootstrap interval of the mean."""
    from marl_gn.analysis.stats import bootstrap_ci

    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.2f} (1 seed)"
    ci = bootstrap_ci(np.array(values))
    return f"{float(ci.mean):.2f} [{float(ci.low):.2f}, {float(ci.high):.2f}]"


def table() -> str:
    """The Markdown table: one row per N, one column per algorithm and per rule."""
    head = ["N", "frames", *ALGORITHMS.values(), *(f"rule: {r}" for r in RULES.values())]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for label, study, frames in ROWS:
        runs = {a: cell(study, a) for a in ALGORITHMS}
        if not any(runs.values()):
            continue
        every = [f for r in runs.values() for f in r]
        scores = [interval([f["final/normalized_score"] for f in runs[a]]) for a in ALGORITHMS]
        rules = [f"{np.mean([f[f'final/reference/{r}'] for f in every]):.2f}" for r in RULES]
        lines.append("| " + " | ".join([label, frames, *scores, *rules]) + " |")
    return "\n".join(lines) + "\n"


def figure(out: Path) -> Path:
    """Final score against N (the rows at one N each), one line per algorithm with its 95%
    interval, the rules dashed; written to ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from marl_gn.analysis.stats import bootstrap_ci

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    per_n = [(int(label.split()[0].rstrip(",")), study) for label, study, _ in ROWS[:4]]
    for algorithm, name in ALGORITHMS.items():
        xs, mean, low, high = [], [], [], []
        for n, study in per_n:
            values = [f["final/normalized_score"] for f in cell(study, algorithm)]
            if len(values) > 1:
                ci = bootstrap_ci(np.array(values))
                xs.append(n)
                mean.append(float(ci.mean))
                low.append(float(ci.mean - ci.low))
                high.append(float(ci.high - ci.mean))
        ax.errorbar(xs, mean, yerr=[low, high], marker="o", capsize=3, label=name)
    for rule, name in RULES.items():
        ys = [
            np.mean([f[f"final/reference/{rule}"] for a in ALGORITHMS for f in cell(s, a)])
            for _, s in per_n
        ]
        ax.plot(
            [n for n, _ in per_n],
            ys,
            "--",
            color="grey",
            alpha=0.5 + 0.3 * (rule == "unclaimed_landmark"),
            label=f"rule: {name}",
        )
    ax.set_xscale("log")
    ax.minorticks_off()
    ax.set_xticks([n for n, _ in per_n], [str(n) for n, _ in per_n])
    ax.set_xlabel("number of agents N (N = 30: the constant-density world)")
    ax.set_ylabel("normalized score (final, 100 episodes)")
    ax.set_title("Cooperative Navigation: mean and 95% interval over 3 seeds")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    return out


def replaced(text: str, new: str) -> str:
    """``text`` with the table between the markers replaced by ``new``."""
    pattern = re.compile(re.escape(START) + r"\n.*?" + re.escape(END), re.S)
    if not pattern.search(text):
        raise ValueError(f"no {START} ... {END} block")
    return pattern.sub(lambda _: f"{START}\n{new}{END}", text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--write", action="store_true", help="update the table in the pages")
    p.add_argument("--figure", type=Path, default=None, help="also draw the figure (PNG)")
    args = p.parse_args(argv)
    if args.figure is not None:
        print(f"wrote {figure(args.figure)}")
    new = table()
    if not args.write:
        print(new, end="")
        return 0
    for page in PAGES:
        page.write_text(replaced(page.read_text(), new))
        print(f"wrote {page.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

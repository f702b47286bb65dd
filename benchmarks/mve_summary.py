"""Value expansion against model-free training (issue 23): when each cell reaches the model-free
score, what its model's error was, and what an update cost.

Reads the finished runs (with a final evaluation) of a ``tuning_study.py`` study with a
``model_free`` cell (``mve_n3``, ``mve_n6``) and prints, per cell, a Markdown row: the final
100-episode score (mean [95% interval] over seeds); the mean periodic score (20 episodes) at the
middle and at the end of training; the first evaluation at which the mean periodic score reaches
the model-free cell's last one (``-``: never); the model's position error after 1 and H recursive
steps on replay; and the time of one round of updates (``time/update_s``: every cell shares the
schedule, so their ratio is the ratio of update costs under the study's load), each of the last
two the mean over seeds of a run's mean over its second half of training.

Usage:
    python benchmarks/mve_summary.py mve_n3 --root docs/results/data/tuning
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from tuning_study import STUDIES, _interval

POSITION_ERROR = "train/model/position_error_"


def _curve(metrics: dict, key: str) -> dict[int, float]:
    return {int(step): value for step, value in metrics.get(key, [])}


def _second_half_mean(metrics: list[dict], key: str) -> str:
    """Mean over runs of each run's mean of ``key`` over its second half; ``"1"`` and ``"H"``
    name the model's position error after 1 and after its most steps; ``-`` where not logged."""
    per_run = []
    for m in metrics:
        name = key
        if key in ("1", "H"):
            errs = sorted((int(k.rsplit("_", 1)[1]), k) for k in m if k.startswith(POSITION_ERROR))
            name = (errs[0] if key == "1" else errs[-1])[1] if errs else None
        values = m.get(name) if name else None
        if values:
            per_run.append(np.mean([v for _, v in values[len(values) // 2 :]]))
    return f"{np.mean(per_run):.3f}" if per_run else "-"


def summarize(root: Path, name: str) -> str:
    """The Markdown table of study ``name`` under ``root`` (its cells' finished seeds)."""
    from marl_gn.runs import read_metrics

    study = STUDIES[name]
    runs = {}
    for cell in study.cells:
        folders = sorted((root / name / cell).glob("seed*/metrics.csv"))
        done = (read_metrics(f.parent) for f in folders)  # finished: with a final evaluation
        runs[cell] = [m for m in done if "final/normalized_score" in m]
    base = [_curve(m, "eval/normalized_score") for m in runs.get("model_free", [])]
    target = np.mean([c[max(c)] for c in base]) if base else np.nan
    lines = [
        "| cell | seeds | final, 100 episodes | periodic at half / end | reaches model-free's "
        f"end ({target:.2f}) at | model error, 1 step / H steps | s per round of updates |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for cell, metrics in runs.items():
        if not metrics:
            continue
        final = [
            m["final/normalized_score"][-1][1] for m in metrics if "final/normalized_score" in m
        ]
        curves = [_curve(m, "eval/normalized_score") for m in metrics]
        steps = sorted(set.intersection(*(set(c) for c in curves)))
        mean = {s: float(np.mean([c[s] for c in curves])) for s in steps}
        half = steps[len(steps) // 2 - 1]
        reach = next((s for s in steps if mean[s] >= target), None)
        errors = [_second_half_mean(metrics, k) for k in ("1", "H")]
        cost = _second_half_mean(metrics, "time/update_s")
        lines.append(
            f"| {cell} | {len(metrics)} | {_interval(final)} | {mean[half]:.2f} at {half // 1000}k"
            f" / {mean[steps[-1]]:.2f} | {f'{reach // 1000}k' if reach else '-'} | "
            f"{errors[0]} / {errors[1]} | {cost} |"
        )
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("study", choices=[s for s in STUDIES if s.startswith("mve_")])
    p.add_argument("--root", type=Path, default=Path("runs/tuning"))
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    table = summarize(args.root, args.study)
    print(table)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(table + "\n")


if __name__ == "__main__":
    main()

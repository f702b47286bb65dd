"""A whole training run of two commits on the same machine, alternated: speed and identity.

For a speed change that must leave behaviour as it is, this runs ``marl-gn train RECIPE`` of the
commit ``--base`` (checked out in a temporary git worktree) and of the working tree, alternately
``--rounds`` times, each with torch 1 thread, on the same seed. It reports

* the seconds of each run, the split of :data:`~marl_gn.control.training.TIME_SPLIT`
  (collection, updates, evaluation, checkpoints, as the run logs them) and its frames per second;
* the ratio base / new of the elapsed time and of each part, the median over rounds (the host's
  speed drifts: each round's two runs are back to back, so the ratio is the number to read);
* whether every logged metric outside ``time/`` is the same in both runs, value for value (the
  oracle of a change that must not change behaviour): it exits 1 naming the first that differs.

``--new REF`` measures a commit instead of the working tree (both then in worktrees, so the
checkout can change while it runs).

Usage:
    python benchmarks/speed_ab.py --base HEAD~3 --recipe quickstart --rounds 2
    python benchmarks/speed_ab.py --base main --recipe spread_n10 control.total_frames=30000 \\
        --json benchmarks/results/speed_ab_n10.json
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PARTS = ("collect_s", "update_s", "eval_s", "checkpoint_s")


def worktree(ref: str, into: Path, name: str) -> Path:
    """A detached git worktree of ``ref`` at ``into/name`` (removed by :func:`remove_worktree`)."""
    path = into / name
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), ref],
        check=True,
        capture_output=True,
    )
    return path


def commit(ref: str) -> str:
    """The commit hash of ``ref``."""
    out = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", ref], check=True, capture_output=True, text=True
    )
    return out.stdout.strip()


def remove_worktree(path: Path) -> None:
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(path)], capture_output=True
    )


def train(tree: Path, recipe: str, overrides: list[str], run_dir: Path) -> dict:
    """One ``marl-gn train`` of the source tree ``tree``; its elapsed time, split and metrics."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    command = [sys.executable, "-m", "marl_gn.cli", "train", recipe, "--no-progress"]
    command += [f"run.dir={run_dir}", "threads=1", "logger.console=false", *overrides]
    start = time.perf_counter()
    subprocess.run(command, check=True, cwd=tree, env=env, capture_output=True)
    return read_run(run_dir, time.perf_counter() - start)


def read_run(run_dir: Path, wall_s: float) -> dict:
    """A finished run's elapsed time, its split, its frame rate over ``wall_s`` seconds of
    process time, and its behaviour: every ``(step, metric, value)`` row outside ``time/``."""
    rows = list(csv.DictReader((run_dir / "metrics.csv").open()))
    last = {r["metric"]: float(r["value"]) for r in rows}
    frames = max(int(r["step"]) for r in rows)
    out = {"wall_s": wall_s, "elapsed_s": last["time/elapsed_s"], "fps": frames / wall_s}
    out.update({p: last[f"time/split/{p}"] for p in PARTS})
    behaviour = [(r["step"], r["metric"], r["value"]) for r in rows]
    out["behaviour"] = [r for r in behaviour if not r[1].startswith("time/")]
    return out


def speedups(base: list[dict], new: list[dict]) -> dict[str, float]:
    """Base over new seconds, the median over rounds, for the elapsed time and each part that
    took at least 0.05 s in every run (shorter parts give no ratio)."""
    return {
        key: statistics.median(b[key] / n[key] for b, n in zip(base, new, strict=True))
        for key in ("elapsed_s", *PARTS)
        if all(run[key] >= 0.05 for run in (*base, *new))
    }


def first_difference(a: list, b: list) -> str | None:
    """The first metric row that differs between two runs, in words; ``None`` when identical."""
    for x, y in zip(a, b, strict=False):
        if x != y:
            return f"step {x[0]} {x[1]}: {x[2]} (base) against {y[2]} (new)"
    if len(a) != len(b):
        return f"{len(a)} metric rows (base) against {len(b)} (new)"
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="the commit to compare against")
    parser.add_argument("--new", help="the commit to measure (default: the working tree)")
    parser.add_argument("--recipe", default="quickstart")
    parser.add_argument("overrides", nargs="*", help="recipe overrides for both runs")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--json", type=Path, help="write the runs and ratios here too")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = worktree(args.base, tmp, "base")
        new = ROOT if args.new is None else worktree(args.new, tmp, "new")
        try:
            runs = {"base": [], "new": []}
            for r in range(args.rounds):
                for name, tree in (("base", base), ("new", new)):
                    run = train(tree, args.recipe, args.overrides, tmp / f"{name}{r}")
                    runs[name].append(run)
                    shown = ", ".join(f"{p} {run[p]:.1f}" for p in PARTS)
                    print(f"round {r} {name}: {run['elapsed_s']:.1f} s ({shown})", flush=True)
        finally:
            remove_worktree(base)
            if new != ROOT:
                remove_worktree(new)
    ratios = speedups(runs["base"], runs["new"])
    print(
        "base / new (median over rounds): " + ", ".join(f"{k} {v:.2f}x" for k, v in ratios.items())
    )
    diff = first_difference(runs["base"][0]["behaviour"], runs["new"][0]["behaviour"])
    rows = len(runs["new"][0]["behaviour"])
    print(f"metrics outside time/: {'identical' if diff is None else 'DIFFER'} ({rows} rows)")
    if args.json:
        for run in (*runs["base"], *runs["new"]):
            run.pop("behaviour")
        new_ref = "working tree" if args.new is None else commit(args.new)
        record = {"base": commit(args.base), "new": new_ref, "recipe": args.recipe}
        record["overrides"] = args.overrides
        record.update(runs=runs, ratios=ratios, identical=diff is None, rows=rows)
        args.json.write_text(json.dumps(record, indent=1))
    if diff is not None:
        print(f"first difference: {diff}")
        sys.exit(1)


if __name__ == "__main__":
    main()

"""Cost of an update with value expansion against a model-free one, in the same run (issue 23).

For each N and algorithm, the learner of ``train_throughput.py`` (torch backend, batch
``--batch-size``, torch 1 thread; the settings of ``--recipe``, by default ``spread_tuned``, the
model-free settings the studies compare against: the local view and TD3's critics) makes
``--updates`` updates per case, the cases interleaved over ``--rounds`` rounds so that the host's
noise falls on all of them alike; the median time per update of each case and its ratio to the
model-free update (``control.model.kind=none``) are printed as a Markdown table.

Usage:
    python benchmarks/expansion_cost.py --ns 3 10 --algorithms maddpg gn_maddpg
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from train_throughput import learner, update_fn

warnings.filterwarnings("ignore")

CASES = {
    "model-free": ["control.model.kind=none"],
    "gn, H = 0 (trained, not used)": ["control.model.kind=gn", "control.model.horizon=0"],
    "gn, H = 1": ["control.model.kind=gn", "control.model.horizon=1"],
    "gn, H = 3": ["control.model.kind=gn", "control.model.horizon=3"],
    "gn, H = 5": ["control.model.kind=gn", "control.model.horizon=5"],
    "in, H = 3": ["control.model.kind=in", "control.model.horizon=3"],
    "mlp, H = 3": ["control.model.kind=mlp", "control.model.horizon=3"],
    "simulator, H = 3": ["control.model.kind=simulator", "control.model.horizon=3"],
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algorithms", nargs="+", default=["maddpg"])
    parser.add_argument("--ns", type=int, nargs="+", default=[3, 10])
    parser.add_argument("--updates", type=int, default=5, help="timed updates per case and round")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--batch-size", type=int, default=512)
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--recipe", default="spread_tuned", help="the settings, a recipe")
    parser.add_argument("--override", nargs="*", default=[], help="KEY=VALUE overrides of it")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print("| algorithm | N | case | ms / update | x model-free |")
    print("| --- | --- | --- | --- | --- |")
    for algorithm in args.algorithms:
        for n in args.ns:
            steps = {}
            for name, overrides in CASES.items():
                torch.manual_seed(0)
                algo, optimizers, buffer, collector, cfg = learner(
                    algorithm,
                    n,
                    "torch",
                    args.num_envs,
                    args.batch_size,
                    [*args.override, *overrides],
                    recipe=args.recipe,
                )
                collector.shutdown()
                steps[name] = update_fn(algo, optimizers, buffer, cfg)
                steps[name]()  # warm-up
            times = {name: [] for name in CASES}
            for _ in range(args.rounds):
                for name, step in steps.items():
                    start = time.perf_counter()
                    for _ in range(args.updates):
                        step()
                    times[name].append((time.perf_counter() - start) / args.updates)
            base = statistics.median(times["model-free"])
            for name, t in times.items():
                ms = statistics.median(t) * 1e3
                ratio = statistics.median(t) / base
                print(f"| {algorithm} | {n} | {name} | {ms:.1f} | {ratio:.2f} |", flush=True)


if __name__ == "__main__":
    main()

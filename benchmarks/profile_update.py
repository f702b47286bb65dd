"""Where the time of one gradient update goes: ``torch.profiler`` over ``update_step``.

For each algorithm and N, the learner of ``train_throughput.py`` (recipe defaults, batch
``--batch-size``, torch 1 thread) makes ``--updates`` profiled updates after two warm-up ones. It
prints the top ops by self CPU time and a summary in shares of the update's self CPU time:

* ``matmul``: ``addmm``, ``mm``, ``bmm``, ``baddbmm``, ``matmul``, ``linear`` (the arithmetic);
* ``copy``: ``cat``, ``copy_``, ``clone``, ``index``/``gather``/``scatter``/``index_select``/
  ``where``/``expand`` materialisation, ``stack``, ``contiguous`` (moving numbers);
* ``elementwise``: everything else that is an ``aten::`` op (relu, add, mul, Adam's foreach ops);
* ``python``: the profiled update's wall time not inside any ``aten::`` op (TensorDict, TorchRL,
  module dispatch, the autograd engine's bookkeeping, and the profiler's own per-op cost, so this
  share is an upper bound; the unprofiled ms/update is printed beside it).

Usage:
    python benchmarks/profile_update.py --algorithms ddpg maddpg gn_maddpg --ns 3 10 30
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile

sys.path.insert(0, str(Path(__file__).parent))
from train_throughput import learner, update_fn

warnings.filterwarnings("ignore")

MATMUL = {"addmm", "mm", "bmm", "baddbmm", "matmul", "linear", "addbmm"}
COPY = {
    "cat",
    "copy_",
    "clone",
    "index",
    "index_select",
    "gather",
    "scatter",
    "scatter_add_",
    "scatter_reduce_",
    "index_add_",
    "index_put_",
    "where",
    "stack",
    "contiguous",
    "_to_copy",
    "segment_reduce",
    "repeat",
    "fill_",
    "zero_",
    "new_zeros",
    "zeros",
    "empty",
    "narrow_copy",
    "embedding_dense_backward",
    "index_select_backward",
}


def _kind(name: str) -> str:
    op = name.removeprefix("aten::")
    if op in MATMUL:
        return "matmul"
    if op in COPY or "scatter" in op or "segment" in op or "index" in op:
        return "copy"
    return "elementwise"


def profile_one(algorithm: str, n: int, args) -> dict:
    """Profile ``args.updates`` updates; the summary shares and the top ops table."""
    algo, optimizers, buffer, collector, cfg = learner(
        algorithm, n, args.backend, args.num_envs, args.batch_size, args.override
    )
    collector.shutdown()
    step = update_fn(algo, optimizers, buffer, cfg)
    step()
    step()
    start = time.perf_counter()
    for _ in range(args.updates):
        step()
    plain = (time.perf_counter() - start) / args.updates
    start = time.perf_counter()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(args.updates):
            step()
    wall = (time.perf_counter() - start) / args.updates
    events = prof.key_averages()
    shares = {"matmul": 0.0, "copy": 0.0, "elementwise": 0.0}
    for ev in events:
        if ev.key.startswith("aten::"):
            shares[_kind(ev.key)] += ev.self_cpu_time_total
    aten = sum(shares.values())
    total = wall * 1e6 * args.updates  # profiled wall time in us
    summary = {k: v / total for k, v in shares.items()}
    summary["python"] = max(0.0, 1 - aten / total)
    top = sorted(
        (ev for ev in events if ev.key.startswith("aten::")),
        key=lambda ev: -ev.self_cpu_time_total,
    )[: args.top]
    rows = [
        (ev.key, ev.self_cpu_time_total / total, ev.count // args.updates, _kind(ev.key))
        for ev in top
    ]
    return {"plain_ms": plain * 1e3, "wall_ms": wall * 1e3, "summary": summary, "top": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algorithms", nargs="+", default=["ddpg", "maddpg", "gn_maddpg"])
    parser.add_argument("--ns", type=int, nargs="+", default=[3, 10, 30])
    parser.add_argument("--updates", type=int, default=3, help="profiled updates per case")
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--backend", default="vmas", help="collects the replay data only")
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--top", type=int, default=8)
    parser.add_argument("--override", nargs="*", default=[], help="recipe overrides")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"batch {args.batch_size}, torch threads 1, backend {args.backend}, {args.override}")
    for n in args.ns:
        for algorithm in args.algorithms:
            r = profile_one(algorithm, n, args)
            s = r["summary"]
            print(
                f"\n{algorithm} N={n}: {r['plain_ms']:.1f} ms/update "
                f"({r['wall_ms']:.1f} profiled); "
                f"matmul {s['matmul']:.0%}, "
                f"copy {s['copy']:.0%}, elementwise {s['elementwise']:.0%}, "
                f"outside aten (python/TensorDict/TorchRL) {s['python']:.0%}"
            )
            for name, share, count, kind in r["top"]:
                print(f"    {name:<32} {share:>5.1%} {count:>5}/update  {kind}")
            sys.stdout.flush()


if __name__ == "__main__":
    main()

"""Where one update's time goes, by part: embedding, critics, targets, actor, backward and step.

For each algorithm and N, the learner of ``train_throughput.py`` with a recipe's settings (default
``quickstart``: the tuned recipe, TD3's critics, the local view; torch backend, 8 environments,
batch ``--batch-size``, torch 1 thread) times each part of ``update_step`` on its own, as the
update calls it, over ``--updates`` replayed batches (the best of ``--repeats`` means):

* ``embedding``: the GN embedding at ``t`` (GN-MADDPG only; inside the critic's pass too);
* ``critics``: the critics' pass at ``t`` (Q1, and the twin head on the same input);
* ``targets``: the TD target (target actors at ``t + 1``, target critics, the minimum);
* ``actor``: the actor loss (the actor's pass, the critic with detached parameters);
* ``update``: one whole update (``update_step``: the parts above, shared where they can be,
  the backward pass, clipping, Adam and the soft update), alternating the delayed-policy phases
  as training does, and ``ms_vs_maddpg``, its ratio to MADDPG's at the same N.

Usage:
    python benchmarks/update_parts.py --ns 3 10 30 --algorithms ddpg maddpg gn_maddpg
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from train_throughput import learner, update_fn

warnings.filterwarnings("ignore")


def _best_ms(fn, calls: int, repeats: int) -> float:
    """The best of ``repeats`` means of ``calls`` calls of ``fn``, in milliseconds."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - start) / calls)
    return 1000 * best


def parts(algorithm: str, n: int, args) -> dict[str, float]:
    """The milliseconds of each part of one update of ``algorithm`` at ``n`` agents."""
    algo, optimizers, buffer, collector, cfg = learner(
        algorithm, n, "torch", 8, args.batch_size, args.override, recipe=args.recipe
    )
    collector.shutdown()
    batches = [buffer.sample() for _ in range(4)]
    loss = next(iter(algo.losses.values()))
    step = update_fn(algo, optimizers, buffer, cfg)
    for _ in range(4):  # warm-up, both phases of a delayed policy
        step()
    out: dict[str, float] = {}
    k = iter(range(10**9))

    def batch():
        return batches[next(k) % len(batches)].clone()

    with torch.no_grad():
        if algo.embedding is not None:
            out["embedding"] = _best_ms(lambda: algo.embedding(batch()), args.updates, args.repeats)
        with loss.value_network_params.to_module(loss.value_network):
            out["critics"] = _best_ms(
                lambda: loss.value_network(batch()), args.updates, args.repeats
            )
        next_value = getattr(loss, "next_value", None)
        if next_value is not None:  # TD3's losses (control.td3)
            out["targets"] = _best_ms(lambda: next_value(batch()), args.updates, args.repeats)
    out["actor"] = _best_ms(lambda: loss.loss_actor(batch()), args.updates, args.repeats)
    out["update"] = _best_ms(step, args.updates, args.repeats)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ns", type=int, nargs="+", default=[3, 10, 30])
    parser.add_argument("--algorithms", nargs="+", default=["ddpg", "maddpg", "gn_maddpg"])
    parser.add_argument("--recipe", default="quickstart")
    parser.add_argument("--batch-size", type=int, default=512)
    parser.add_argument("--updates", type=int, default=20, help="calls per timing")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--override", nargs="*", default=[], help="recipe overrides")
    parser.add_argument("--json", type=Path, help="write the table here too")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    for n in args.ns:
        by_algorithm = {a: parts(a, n, args) for a in args.algorithms}
        base = by_algorithm.get("maddpg", {}).get("update")
        for algorithm, times in by_algorithm.items():
            if base:
                times["ms_vs_maddpg"] = times["update"] / base
            rows.append({"algorithm": algorithm, "n": n, **times})
            shown = ", ".join(f"{k} {v:.2f}" for k, v in times.items())
            print(f"{algorithm:10s} N={n:3d}: {shown}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

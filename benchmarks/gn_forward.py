"""Forward+backward time of the GN block: PyG message passing vs a dense ``[B, N, N, F]`` reference.

Both paths share one :class:`marl_gn.graph.GNBlock` (the paper's global-free block, sum
aggregation), so the benchmark also checks that they agree. The dense reference evaluates ``phi_e``
on all ``N * N`` ordered pairs and masks the non-edges; the PyG path evaluates it on the edges only.
Rows are fully connected graphs (``E = N(N-1)``) and a k-NN graph at ``N = 100``, for which the
dense reference still pays for all ``N^2`` pairs.

Run::

    python benchmarks/gn_forward.py            # B=1024, N = 3, 10, 30 and k-NN (k=8) at N=100
    python benchmarks/gn_forward.py --device cuda --threads 0
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch
from torch import Tensor

from marl_gn.graph import GNBlock, fully_connected, knn_graph


def dense_reference(block: GNBlock, x: Tensor, adjacency: Tensor) -> Tensor:
    """Eq. 1-2 with sum aggregation on dense tensors; ``adjacency[..., r, s]`` marks edge s -> r."""
    batch, num_nodes, features = x.shape
    receivers = x.unsqueeze(2).expand(batch, num_nodes, num_nodes, features)
    senders = x.unsqueeze(1).expand(batch, num_nodes, num_nodes, features)
    edges = block.phi_e(torch.cat([receivers, senders], dim=-1))  # [B, N, N, F_e]
    incoming = (edges * adjacency.unsqueeze(-1).to(edges.dtype)).sum(dim=2)
    return block.phi_v(torch.cat([incoming, x], dim=-1))


def dense_adjacency(edge_index: Tensor, num_nodes: int) -> Tensor:
    """Boolean ``[*B, N, N]`` (receiver, sender) mask of a local edge index ``[*B, 2, E]``."""
    adjacency = torch.zeros(*edge_index.shape[:-2], num_nodes * num_nodes, dtype=torch.bool)
    flat = edge_index[..., 1, :] * num_nodes + edge_index[..., 0, :]
    adjacency.scatter_(-1, flat, True)
    return adjacency.view(*edge_index.shape[:-2], num_nodes, num_nodes)


def time_call(fn: Callable[[], Tensor], params: list[Tensor], repeats: int, warmup: int) -> float:
    """Median seconds of one forward + backward pass."""
    times = []
    for i in range(warmup + repeats):
        for p in params:
            p.grad = None
        sync()
        start = time.perf_counter()
        fn().square().mean().backward()
        sync()
        if i >= warmup:
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def sync() -> None:
    if torch.cuda.is_available():
        torch.cuda.synchronize()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batch", type=int, default=1024, help="graphs per call B")
    parser.add_argument(
        "--nodes", type=int, nargs="+", default=[3, 10, 30], help="fully connected N"
    )
    parser.add_argument("--knn-nodes", type=int, default=100, help="N of the k-NN row (0: skip)")
    parser.add_argument("--k", type=int, default=8, help="neighbours per node in the k-NN row")
    parser.add_argument("--features", type=int, default=8, help="node in/out features F")
    parser.add_argument("--hidden", type=int, default=32, help="hidden width of phi_e and phi_v")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: leave default)")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    device = torch.device(args.device)

    rows = [("full", n) for n in args.nodes]
    if args.knn_nodes:
        rows.append(("knn", args.knn_nodes))
    print(
        f"GNBlock forward+backward, B={args.batch}, F={args.features}, hidden={args.hidden}, "
        f"device={device}, threads={torch.get_num_threads()}, median of {args.repeats}"
    )
    header = f"{'graph':>9} {'N':>4} {'E/graph':>8} {'pyg ms':>9} {'dense ms':>9} {'pyg/dense':>9}"
    print(header + f" {'pyg ns/edge':>11} {'dense ns/pair':>13} {'max |diff|':>10}")
    for kind, n in rows:
        block = GNBlock(args.features, args.features, hidden_features=args.hidden).to(device)
        params = list(block.parameters())
        x = torch.randn(args.batch, n, args.features, device=device, requires_grad=True)
        if kind == "full":
            edge_index = fully_connected(n)
            pyg = lambda b=block, x=x: b(x)  # noqa: E731 - cached fully connected index
        else:
            edge_index = knn_graph(torch.rand(args.batch, n, 2), k=args.k)
            local = edge_index.to(device)
            pyg = lambda b=block, x=x, e=local: b(x, e)  # noqa: E731
        adjacency = dense_adjacency(edge_index, n).to(device)
        dense = lambda b=block, x=x, a=adjacency: dense_reference(b, x, a)  # noqa: E731
        with torch.no_grad():
            diff = (pyg() - dense()).abs().max().item()
        t_pyg = time_call(pyg, [*params, x], args.repeats, args.warmup)
        t_dense = time_call(dense, [*params, x], args.repeats, args.warmup)
        edges = edge_index.size(-1)
        label = "full" if kind == "full" else f"knn k={args.k}"
        print(
            f"{label:>9} {n:>4} {edges:>8} {t_pyg * 1e3:>9.2f} {t_dense * 1e3:>9.2f} "
            f"{t_pyg / t_dense:>9.2f} {t_pyg * 1e9 / (args.batch * edges):>11.0f} "
            f"{t_dense * 1e9 / (args.batch * n * n):>13.0f} {diff:>10.1e}"
        )


if __name__ == "__main__":
    main()

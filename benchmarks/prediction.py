"""Next-state prediction: MLP vs Interaction Network vs GN module at 3 and 10 agents.

Trains each model with the shipped recipe (``marl_gn/recipes/predict_state_{gn,in,mlp}.yaml``) at
each number of agents, then writes, from one run:

- a Markdown table of position MSE at horizons 1, 5, 20, 100 under the three protocols, with the
  constant-velocity baseline and the exact physics beside the models;
- the paper's Fig. 7 (MLP and Interaction Network side by side, x over 100 steps, 3 and 10 agents)
  and Fig. 5 (the GN module's rollouts) as PNG files.

Usage::

    python benchmarks/prediction.py --iterations 3000 --out docs/results
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

from marl_gn.config import load_recipe
from marl_gn.prediction.report import markdown_table, plot_rollouts
from marl_gn.prediction.train import train_predictor

MODELS = ("mlp", "in", "gn")


def run_one(model: str, n: int, args: argparse.Namespace, root: Path) -> Path:
    run_dir = root / f"{model}_n{n}"
    overrides = [
        f"env.num_agents={n}",
        f"predict.iterations={args.iterations}",
        f"predict.eval_every={args.iterations}",
        f"predict.checkpoint_every={args.iterations}",
        f"seed={args.seed}",
        "predict.progress=false",
        "logger.console=false",
        f"run.dir={run_dir}",
    ]
    cfg = load_recipe(f"predict_state_{model}", overrides)
    start = time.perf_counter()
    train_predictor(cfg, run_dir)
    print(f"{model} N={n}: {time.perf_counter() - start:.0f} s", flush=True)
    return run_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=3000)
    parser.add_argument("--agents", type=int, nargs="+", default=[3, 10])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--runs", type=Path, default=Path("runs/benchmark_prediction"))
    parser.add_argument("--out", type=Path, default=Path("docs/results"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    dirs = {(m, n): run_one(m, n, args, args.runs) for n in args.agents for m in MODELS}

    rows = []
    for (model, n), run_dir in dirs.items():
        with (run_dir / "errors.csv").open() as f:
            header, *lines = [line.strip().split(",") for line in f]
        for cells in lines:
            row = dict(zip(header, cells, strict=True))
            if row["model"] in (model, "constant_velocity", "exact_physics") and (
                row["model"] == model or model == MODELS[0]
            ):
                rows.append(
                    {"N": n, **{k: (float(v) if k[0] == "h" else v) for k, v in row.items()}}
                )
    table = markdown_table(rows)
    (args.out / "prediction_errors.md").write_text(
        f"Position MSE by horizon, {args.iterations} iterations, seed {args.seed}.\n\n{table}"
    )
    print(table)

    for n in args.agents:
        states = None
        panels = {}
        for model in ("mlp", "in", "gn"):
            saved = torch.load(dirs[(model, n)] / "rollouts.pt", weights_only=True)
            states = saved["states"]
            panels[f"{model}, given velocity"] = saved["predictions"][model]["given_velocity"]
            panels[f"{model}, recursive"] = saved["predictions"][model]["recursive"]
        fig7 = {k: v for k, v in panels.items() if k.split(",")[0] in ("mlp", "in")}
        plot_rollouts(
            states,
            fig7,
            args.out / f"fig7_mlp_vs_in_n{n}.png",
            episodes=(0,),
            title=f"{n} agents: MLP (left) vs Interaction Network (right), x over 100 steps",
        )
        fig5 = {k: v for k, v in panels.items() if k.startswith("gn")}
        plot_rollouts(
            states,
            fig5,
            args.out / f"fig5_gn_n{n}.png",
            title=f"{n} agents: GN module, x over 100 steps (two rollouts)",
        )


if __name__ == "__main__":
    main()

"""Outputs of a prediction run: the error table, the rollouts and the paper-style plots."""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from marl_gn.prediction.data import Trajectories
from marl_gn.prediction.rollout import HORIZONS
from marl_gn.runs.figures import pyplot

ERRORS_CSV = "errors.csv"
ERRORS_MD = "errors.md"
ROLLOUTS_FILE = "rollouts.pt"
ROLLOUT_PLOT = "rollout_x.png"
HORIZON_PLOT = "horizon_errors.png"
SAVED_EPISODES = 4
MIN_ERROR = 1e-12
"""Floor of errors on the log-scale horizon plots (the exact baselines reach 0)."""


def error_rows(errors: Mapping[str, Mapping[str, Any]], horizon: int) -> list[dict[str, Any]]:
    """One row per model and protocol: position MSE at the report horizons (1, 5, 20, 100)."""
    rows = []
    for model, metrics in errors.items():
        for key, value in metrics.items():
            if not (isinstance(value, Tensor) and key.endswith("_position_mse")):
                continue
            row = {"model": model, "protocol": key.removesuffix("_position_mse")}
            row.update({f"h{h}": float(value[h - 1]) for h in HORIZONS if h <= horizon})
            rows.append(row)
    return rows


def read_error_rows(path: str | Path) -> list[dict[str, Any]]:
    """Read an ``errors.csv`` (or the run folder holding it) back into :func:`error_rows` rows.

    Returns:
        list of dict: ``model`` and ``protocol`` (str), then ``h1``, ``h5``... (float), in the
        file's order.
    """
    path = Path(path)
    if path.is_dir():
        path = path / ERRORS_CSV
    with path.open(newline="") as f:
        return [
            {k: v if k in ("model", "protocol") else float(v) for k, v in row.items()}
            for row in csv.DictReader(f)
        ]


def format_horizon_axes(ax, title: str = "") -> None:
    """The style of every horizon plot: log-scale position MSE against the horizon in steps."""
    ax.set_yscale("log")
    ax.set_xlabel("horizon (steps)")
    ax.set_ylabel("position MSE")
    ax.set_title(title, fontsize=10)


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Rows of :func:`error_rows` as a Markdown table."""
    if not rows:
        return ""
    cols = list(rows[0])
    lines = ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    for row in rows:
        cells = [f"{v:.3g}" if isinstance(v, float) else str(v) for v in row.values()]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_rollouts(
    states: Tensor,
    predictions: Mapping[str, Tensor],
    path: str | Path,
    *,
    episodes: Sequence[int] = (0, 1),
    coordinate: int = 2,
    title: str = "",
) -> Path:
    """Paper Fig. 5 / 7: true (solid) and predicted (dashed) x of every agent over time.

    Args:
        states (Tensor): true states ``[E, H + 1, N, 4]``.
        predictions (mapping): label -> predicted states ``[E, H + 1, N, 4]``, one column each.
        path (str or Path): the PNG to write.
        episodes (sequence of int): one row per episode (paper: two rollouts).
        coordinate (int): state column to plot (2 = x).
    """
    plt = pyplot()

    labels = list(predictions)
    fig, axes = plt.subplots(
        len(episodes), len(labels), figsize=(4.2 * len(labels), 2.8 * len(episodes)), squeeze=False
    )
    steps = range(states.shape[1])
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for row, ep in enumerate(episodes):
        for col, label in enumerate(labels):
            ax = axes[row][col]
            for agent in range(states.shape[2]):
                c = colors[agent % len(colors)]
                ax.plot(steps, states[ep, :, agent, coordinate], color=c, lw=1.2)
                ax.plot(steps, predictions[label][ep, :, agent, coordinate], "--", color=c, lw=1.2)
            ax.set_title(f"{label}, rollout {row + 1}", fontsize=9)
            ax.set_xlabel("step")
            if col == 0:
                ax.set_ylabel("x (solid: true, dashed: predicted)", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_horizon_errors(curves: Mapping[str, Tensor], path: str | Path, title: str = "") -> Path:
    """Position MSE against the horizon, one line per label, log scale."""
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for label, curve in curves.items():
        ax.plot(range(1, curve.numel() + 1), curve.clamp_min(MIN_ERROR), label=label)
    format_horizon_axes(ax, title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def write_outputs(
    run_dir: str | Path,
    data: Trajectories,
    rollouts: Mapping[str, Mapping[str, Tensor]],
    errors: Mapping[str, Mapping[str, Any]],
    horizon: int,
) -> dict[str, str]:
    """Write ``errors.csv``, ``errors.md``, ``rollouts.pt`` and the two plots to ``run_dir``.

    ``rollouts`` maps a model name to its predictions per protocol; the first model is the learnt
    one, the others are references.
    """
    run_dir = Path(run_dir)
    rows = error_rows(errors, horizon)
    tmp = run_dir / f".{ERRORS_CSV}.tmp"  # renamed when whole: plot never reads a cut file
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(run_dir / ERRORS_CSV)
    (run_dir / ERRORS_MD).write_text(markdown_table(rows))
    states = data.states_through_time()[:SAVED_EPISODES, : horizon + 1]
    saved = {
        "states": states.clone(),
        "predictions": {
            m: {p: t[:SAVED_EPISODES].clone() for p, t in per.items()}
            for m, per in rollouts.items()
        },
    }
    torch.save(saved, run_dir / ROLLOUTS_FILE)
    learnt = next(iter(rollouts))
    episodes = tuple(range(min(2, states.shape[0])))
    plot_rollouts(
        states,
        {
            f"{learnt}, given velocity": saved["predictions"][learnt]["given_velocity"],
            f"{learnt}, recursive": saved["predictions"][learnt]["recursive"],
        },
        run_dir / ROLLOUT_PLOT,
        episodes=episodes,
        title=f"{data.num_agents} agents: x over {horizon} steps",
    )
    curves = {
        f"{m}, {p}": errors[m][f"{p}_position_mse"]
        for m in errors
        for p in ("given_velocity", "recursive")
    }
    plot_horizon_errors(curves, run_dir / HORIZON_PLOT, title=f"{data.num_agents} agents")
    return {
        "errors": str(run_dir / ERRORS_MD),
        "rollouts": str(run_dir / ROLLOUTS_FILE),
        "plots": f"{run_dir / ROLLOUT_PLOT}, {run_dir / HORIZON_PLOT}",
    }

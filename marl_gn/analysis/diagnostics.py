"""The diagnostics of training runs in one figure: ``marl-gn plot RUN_DIR... --diagnostics``.

A grid of panels against frames, one per question of :data:`PANELS` (is the score moving, does
the critic over-estimate, is the TD error falling, are the gradients vanishing or clipped, are
the actions saturated or collapsed, how much noise is left), each drawing every metric of the
runs that its patterns match (``docs/metrics.md``): one line per run and metric, not a mean over
seeds, so that a single stalled seed shows. A final evaluation (``final/normalized_score``) is a
star at the last frame; the scripted references (``eval/reference/<name>``) dashed lines, and
the gradient clip (``control.max_grad_norm``) a dotted one.

Example:
    >>> [title for title, _, _ in PANELS][:3]
    ['normalized score', 'Q against Monte-Carlo return (evaluation)', 'TD error (per group)']
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

from marl_gn.analysis.grouping import Run
from marl_gn.config import RecipeError
from marl_gn.runs.figures import pyplot

GROUP = r"[^/]+"
GRADIENTS = "gradient norm before clipping"
PANELS: tuple[tuple[str, tuple[str, ...], bool], ...] = (
    (
        "normalized score",
        (r"eval/normalized_score", r"final/normalized_score", r"eval/reference/.+"),
        False,
    ),
    (
        "Q against Monte-Carlo return (evaluation)",
        (rf"eval/{GROUP}/q", rf"eval/{GROUP}/mc_return"),
        False,
    ),
    ("TD error (per group)", (rf"train/{GROUP}/td_error",), True),
    (
        GRADIENTS,
        (
            rf"train/{GROUP}/actor_grad_norm",
            rf"train/{GROUP}/critic_grad_norm",
            r"train/embedding/grad_norm",
        ),
        True,
    ),
    ("action saturation (within 1e-3 of a bound)", (rf"train/{GROUP}/action_saturation",), False),
    ("action mean and std", (rf"train/{GROUP}/action_mean", rf"train/{GROUP}/action_std"), False),
    ("exploration scale", (rf"train/{GROUP}/exploration_scale",), False),
)
"""``(title, metric patterns, log scale)`` of every panel, in order."""
COLUMNS = 4


def panel_metrics(runs: Sequence[Run], patterns: Sequence[str]) -> list[str]:
    """The metrics of any of ``runs`` that match one of ``patterns`` (whole names), in pattern
    order, then name order.

    Example:
        >>> from pathlib import Path
        >>> run = Run(Path("r"), None, {"train/a/q": [], "train/td_error": [],
        ...                             "train/a/td_error": []}, "train")
        >>> panel_metrics([run], [r"train/[^/]+/td_error"])
        ['train/a/td_error']
    """
    have = sorted(set().union(*(r.metrics for r in runs)))
    out: dict[str, None] = {}
    for pattern in patterns:
        out.update(dict.fromkeys(m for m in have if re.fullmatch(pattern, m)))
    return list(out)


def diagnostics_figure(runs: Sequence[Run]):
    """The :data:`PANELS` of ``runs`` against frames (see the module docstring).

    Returns:
        matplotlib.figure.Figure: Close it with :func:`~marl_gn.analysis.plots.save_figure`.

    Raises:
        RecipeError: No run logged any diagnostic.
    """
    found = [(title, panel_metrics(runs, patterns), log) for title, patterns, log in PANELS]
    if not any(metrics for _, metrics, _ in found):
        raise RecipeError(
            "no run logged diagnostics (train/<group>/..., eval/<group>/q; docs/metrics.md)",
            source="--diagnostics",
        )
    plt = pyplot()
    rows = math.ceil(len(found) / COLUMNS)
    fig, axes = plt.subplots(rows, COLUMNS, figsize=(4.6 * COLUMNS, 3.4 * rows), squeeze=False)
    for ax, (title, metrics, log) in zip(axes.flat, found, strict=False):
        for run in runs:
            for metric in metrics:
                _draw(ax, run, metric, label=_label(run, metric, len(runs)))
        if title == GRADIENTS and metrics:
            for clip in sorted({r.config.control.max_grad_norm for r in runs if r.config}):
                ax.axhline(clip, color="gray", linestyle=":", label=f"clip {clip:g}")
        if not metrics:
            ax.text(0.5, 0.5, "not logged", ha="center", va="center", transform=ax.transAxes)
        elif log:
            ax.set_yscale("log")
        if metrics:
            ax.legend(fontsize=7)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("frames")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(found) :]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


def _label(run: Run, metric: str, n_runs: int) -> str:
    return metric if n_runs == 1 else f"{run.path.name}: {metric}"


def _draw(ax, run: Run, metric: str, *, label: str) -> None:
    series = sorted((s, v) for s, v in run.metrics.get(metric, ()) if math.isfinite(v))
    if not series:
        return
    steps, values = zip(*series, strict=True)
    if metric.startswith("final/"):
        ax.plot(steps, values, marker="*", markersize=12, linestyle="none", label=label)
    elif metric.startswith("eval/reference/"):
        ax.plot(steps, values, linestyle="--", linewidth=1, label=label)
    else:
        ax.plot(steps, values, marker="." if len(steps) < 50 else None, label=label)

"""The progress bar of ``marl-gn train``: frames, frames per second and the training return."""

from __future__ import annotations

import sys


def progress_bar(enabled: bool, total: int, initial: int):
    """A tqdm bar over ``total`` frames starting at ``initial`` (disabled unless ``enabled``)."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit="frame",
        disable=not enabled,
        file=sys.stderr,
        dynamic_ncols=True,
    )


def show_batch(bar, frames: int, metrics: dict[str, float]) -> None:
    """Advance ``bar`` by a batch of ``frames`` and show its speed and training return."""
    bar.update(frames)
    bar.set_postfix(
        fps=f"{metrics['time/fps']:.0f}",
        ret=f"{metrics['train/episode_return']:.2f}",
        refresh=False,
    )

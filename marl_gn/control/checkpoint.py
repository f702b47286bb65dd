"""Training checkpoints: one atomic file that a run resumes from, loaded with ``weights_only``.

``RUN_DIR/checkpoint.pt`` holds plain containers of tensors and numbers only::

    {"format": "marl_gn.train/1", "algo": state_dict (actors, critics, targets, GN, noise),
     "optimizers": {...}, "counters": {"frames", "updates", "batches", "elapsed_s"},
     "rng": {"torch", "numpy", "python"}, "wandb_id": str | None, "buffer": {...} | None}

It is written with :func:`marl_gn.io.atomic_save` (temporary file, fsync,
rename), so a kill at any moment leaves the previous checkpoint or the new one, never a torn file.

Example:
    >>> import tempfile, torch
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = save_checkpoint(Path(d) / CHECKPOINT_FILE, {"counters": {"frames": 100}})
    ...     load_checkpoint(path)["counters"]
    {'frames': 100}
"""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torchrl.data import PrioritizedSampler, TensorDictReplayBuffer

from marl_gn.io import atomic_save

FORMAT = "marl_gn.train/1"
CHECKPOINT_FILE = "checkpoint.pt"
_TREES = ("_sum_tree", "_min_tree")


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Write ``state`` (plus the format tag) atomically to ``path``."""
    return atomic_save({"format": FORMAT, **state}, path)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a training checkpoint with ``torch.load(weights_only=True)``.

    Raises:
        FileNotFoundError: No checkpoint at ``path``.
        ValueError: The file is not a ``marl_gn`` training checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no training checkpoint at {path}")
    state = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise ValueError(f"{path} is not a marl_gn training checkpoint (format {FORMAT})")
    state.pop("format")
    return state


def rng_state() -> dict[str, Any]:
    """The torch, NumPy and Python random states, as plain tensors and numbers."""
    kind, keys_, pos, has_gauss, cached = np.random.get_state()
    version, internal, gauss = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {
            "kind": kind,
            "keys": torch.from_numpy(keys_.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },
        "python": {"version": version, "internal": list(internal), "gauss": gauss},
    }


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` returned."""
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    keys_ = n["keys"].numpy().astype(np.uint32)
    np.random.set_state((n["kind"], keys_, n["pos"], n["has_gauss"], n["cached"]))
    p = state["python"]
    random.setstate((p["version"], tuple(p["internal"]), p["gauss"]))


def buffer_state(buffer: TensorDictReplayBuffer) -> dict[str, Any]:
    """The replay buffer's ``state_dict`` with prioritized-sampler trees as plain tensors."""
    state = buffer.state_dict()
    sampler = buffer.sampler
    if isinstance(sampler, PrioritizedSampler):
        n = len(buffer)
        state["_sampler"] = dict(state["_sampler"])
        for name in _TREES:
            state["_sampler"][name] = torch.as_tensor(
                getattr(sampler, name)[torch.arange(n)]
            ).clone()
    return state


def load_buffer_state(buffer: TensorDictReplayBuffer, state: dict[str, Any]) -> None:
    """Restore what :func:`buffer_state` returned into a buffer built the same way."""
    sampler = buffer.sampler
    trees = {}
    if isinstance(sampler, PrioritizedSampler):
        state = {**state, "_sampler": dict(state["_sampler"])}
        trees = {name: state["_sampler"].pop(name) for name in _TREES}
        for name in _TREES:
            state["_sampler"][name] = getattr(sampler, name)
    buffer.load_state_dict(state)
    for name, values in trees.items():
        if len(values):
            getattr(sampler, name)[torch.arange(len(values))] = values


def save_training(
    path: str | Path,
    *,
    algo: torch.nn.Module,
    optimizers: dict[str, torch.optim.Optimizer],
    buffer: TensorDictReplayBuffer,
    counters: dict[str, Any],
    wandb_id: str | None,
    save_buffer: bool = True,
) -> Path:
    """Write the whole training state to ``path``: what :func:`restore_training` reads back.

    Args:
        path (str | Path): The checkpoint file (``RUN_DIR/checkpoint.pt``).
        algo (nn.Module): The learner (actors, critics, targets, GN, exploration state).
        optimizers (dict[str, Optimizer]): The optimizers by name.
        buffer (TensorDictReplayBuffer): The replay buffer.
        counters (dict): ``frames``, ``updates``, ``batches``, ``elapsed_s``.
        wandb_id (str | None): The W&B run to continue on resume.
        save_buffer (bool, default True): Include the replay buffer (exact resume).
    """
    return save_checkpoint(
        path,
        {
            "algo": algo.state_dict(),
            "optimizers": {k: o.state_dict() for k, o in optimizers.items()},
            "counters": dict(counters),
            "rng": rng_state(),
            "wandb_id": wandb_id,
            "buffer": buffer_state(buffer) if save_buffer else None,
        },
    )


def restore_training(
    path: str | Path,
    *,
    algo: torch.nn.Module,
    optimizers: dict[str, torch.optim.Optimizer],
    buffer: TensorDictReplayBuffer,
) -> tuple[dict[str, Any], str | None, dict[str, Any]]:
    """Load what :func:`save_training` wrote into objects built as the saved ones were.

    The random states are returned, not applied: the caller sets them (:func:`set_rng_state`)
    once everything that draws while it is built (the collector) exists.

    Returns:
        ``(counters, wandb_id, rng)``.

    Raises:
        FileNotFoundError, ValueError: As :func:`load_checkpoint`.
    """
    state = load_checkpoint(path)
    algo.load_state_dict(state["algo"])
    for name, opt in optimizers.items():
        opt.load_state_dict(state["optimizers"][name])
    if state["buffer"] is not None:
        load_buffer_state(buffer, state["buffer"])
    return state["counters"], state["wandb_id"], state["rng"]

"""Training checkpoints: one atomic file that a run resumes from, loaded with ``weights_only``.

``RUN_DIR/checkpoint.pt`` holds plain containers of tensors and numbers only::

    {"format": "marl_gn.train/1", "algo": state_dict (actors, critics, targets, GN, noise),
     "optimizers": {...}, "schedulers": {...} (control.lr_schedule; empty for constant),
     "counters": {"frames", "updates", "batches", "elapsed_s"},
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

import shutil
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict
from torchrl.data import PrioritizedSampler, TensorDictReplayBuffer

from marl_gn.errors import FileFormatError, ResourceError, first_line, os_error
from marl_gn.io import atomic_save, load_torch_file, tensor_bytes
from marl_gn.runs.seeding import global_random_states, set_global_random_states

FORMAT = "marl_gn.train/1"
CHECKPOINT_FILE = "checkpoint.pt"
_TREES = ("_sum_tree", "_min_tree")


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Write ``state`` (plus the format tag) atomically to ``path``."""
    return atomic_save({"format": FORMAT, **state}, path)


def load_checkpoint(path: str | Path, *, mmap: bool = False) -> dict[str, Any]:
    """Read a training checkpoint with ``torch.load(weights_only=True)``.

    Args:
        path (str | Path): The file (``RUN_DIR/checkpoint.pt``).
        mmap (bool, default False): Map the file (read the counters without the buffer).

    Raises:
        MissingFileError: No checkpoint at ``path`` (a ``FileNotFoundError``).
        FileFormatError: The file is empty, truncated or not a ``marl_gn`` training checkpoint
            (a ``ValueError``).
    """
    return load_torch_file(path, what="a marl_gn training checkpoint", format=FORMAT, mmap=mmap)


def rng_state() -> dict[str, Any]:
    """The torch, NumPy and Python random states, as plain tensors and numbers
    (:func:`marl_gn.runs.seeding.global_random_states`)."""
    return global_random_states()


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` returned."""
    set_global_random_states(state)


def buffer_state(buffer: TensorDictReplayBuffer) -> dict[str, Any]:
    """The replay buffer's ``state_dict``, with only its filled rows and with prioritized-sampler
    trees as plain tensors.

    TorchRL's ``state_dict`` holds the whole pre-allocated storage (``control.replay.size`` rows
    from the first write on); a buffer that is not full yet keeps its ``len(buffer)`` rows only,
    as ``{"rows": nested dict of tensors, "len": n}`` in place of the storage's state.
    """
    state = buffer.state_dict()
    n, storage = len(buffer), buffer.storage
    if 0 < n < storage.max_size:
        state["_storage"] = {"rows": storage[:n].clone().to_dict(), "len": n}  # not views
    sampler = buffer.sampler
    if isinstance(sampler, PrioritizedSampler):
        state["_sampler"] = dict(state["_sampler"])
        for name in _TREES:
            state["_sampler"][name] = torch.as_tensor(
                getattr(sampler, name)[torch.arange(n)]
            ).clone()
    return state


def load_buffer_state(buffer: TensorDictReplayBuffer, state: dict[str, Any]) -> None:
    """Restore what :func:`buffer_state` returned into a buffer built the same way."""
    if "rows" in state["_storage"]:  # the filled rows: written into a storage of full size
        n = state["_storage"]["len"]
        rows = TensorDict(state["_storage"]["rows"], batch_size=[n])
        buffer.storage.set(torch.arange(n), rows.to(buffer.storage.device))
        state = {**state, "_storage": buffer.storage.state_dict()}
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
    keep_free_mb: float = 0.0,
    schedulers: dict[str, Any] | None = None,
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
        keep_free_mb (float, default 0.0): Disk space the new file must leave free.
        schedulers (dict[str, LRScheduler] | None): The learning-rate schedulers by name.

    Raises:
        ResourceError: The disk cannot hold the checkpoint and ``keep_free_mb`` besides (checked
            before writing), or filled up while writing; the previous checkpoint is left whole.
    """
    path = Path(path)
    state = {
        "algo": algo.state_dict(),
        "optimizers": {k: o.state_dict() for k, o in optimizers.items()},
        "schedulers": {k: s.state_dict() for k, s in (schedulers or {}).items()},
        "counters": dict(counters),
        "rng": rng_state(),
        "wandb_id": wandb_id,
        "buffer": buffer_state(buffer) if save_buffer else None,
    }
    need = tensor_bytes(state)
    free = shutil.disk_usage(path.parent).free
    if free - need < keep_free_mb * 1e6:
        raise ResourceError(
            f"{path}: a checkpoint of {_mb(need)} would leave {_mb(free - need)} free on its "
            f"disk, below control.checkpoint.keep_free_mb={keep_free_mb:g}; {_then(path)}"
        )
    try:
        return save_checkpoint(path, state)
    except OSError as err:
        error = os_error(err, f"writing {path}", hint=_then(path))
        if error is None:
            raise
        raise error from None


def _mb(size: int) -> str:
    return f"{size / 1e6:.1f} MB" if abs(size) >= 1e5 else f"{size / 1e3:.0f} kB"


def _then(path: Path) -> str:
    """What to do once space is freed, with or without an earlier checkpoint."""
    if path.is_file():
        return (
            f"the last checkpoint is kept: free space, then continue with "
            f"`marl-gn train --resume {path.parent}`"
        )
    return "no checkpoint was written yet: free space, then start the run again"


def restore_training(
    path: str | Path,
    *,
    algo: torch.nn.Module,
    optimizers: dict[str, torch.optim.Optimizer],
    buffer: TensorDictReplayBuffer,
    schedulers: dict[str, Any] | None = None,
) -> tuple[dict[str, Any], str | None, dict[str, Any]]:
    """Load what :func:`save_training` wrote into objects built as the saved ones were.

    The random states are returned, not applied: the caller sets them (:func:`set_rng_state`)
    once everything that draws while it is built (the collector) exists.

    Returns:
        ``(counters, wandb_id, rng)``.

    Raises:
        MissingFileError, FileFormatError: As :func:`load_checkpoint`; also a checkpoint whose
            contents do not fit the objects built from the recipe.
    """
    state = load_checkpoint(path)
    wrong = _weights_mismatch(algo.state_dict(), state.get("algo"))
    if wrong:
        raise FileFormatError(path, f"does not fit the run's recipe.yaml ({wrong}); {_ANOTHER}")
    try:
        algo.load_state_dict(state["algo"])
        for name, opt in optimizers.items():
            opt.load_state_dict(state["optimizers"][name])
        for name, scheduler in (schedulers or {}).items():
            scheduler.load_state_dict(state["schedulers"][name])
        if state["buffer"] is not None:
            load_buffer_state(buffer, state["buffer"])
        return state["counters"], state["wandb_id"], state["rng"]
    except (KeyError, TypeError, ValueError, RuntimeError) as err:  # another run's, or damaged
        raise FileFormatError(
            path, f"does not fit the run's recipe.yaml ({_cause(err)}); {_ANOTHER}"
        ) from None


_ANOTHER = (
    "another run wrote it, or it was changed: put back this run's own checkpoint.pt, or start "
    "a new run with `marl-gn train`"
)


def _weights_mismatch(own: dict[str, torch.Tensor], saved: Any) -> str:
    """The first difference between the learner's weights and a checkpoint's, named; ``""``
    when the names and shapes all agree."""
    if not isinstance(saved, dict):
        return "no network weights"
    for name, value in own.items():
        found = saved.get(name)
        if found is None:
            missing = sum(k not in saved for k in own)
            return f"{missing} weights of the recipe's networks missing, e.g. {name}"
        shape = getattr(found, "shape", None)
        if shape != value.shape:
            shown = "not a tensor" if shape is None else f"of shape {list(shape)}"
            return f"{name}: {shown} in the file, {list(value.shape)} for the recipe"
    extra = [k for k in saved if k not in own]
    if extra:
        return f"{len(extra)} weights that the recipe's networks do not have, e.g. {extra[0]}"
    return ""


def _cause(err: BaseException) -> str:
    """The first line of the innermost cause of ``err``, without the TensorDict it prints."""
    while err.__cause__ is not None:
        err = err.__cause__
    if isinstance(err, KeyError):
        return f"no entry {err.args[0]!r}" if err.args else "a missing entry"
    text = first_line(err).partition("TensorDict(")[0].rstrip(" :")
    return text.removesuffix(" in tensordict") or type(err).__name__

"""Predictor checkpoints: a trained graph model with what is needed to rebuild it.

A checkpoint is a plain ``torch.save`` file that loads with ``torch.load(weights_only=True)``::

    {"format": "marl_gn.predictor/1", "model_name": "gn", "model_kwargs": {...},
     "state_dict": {...}, "meta": {...}}

``model_name`` picks the class from :data:`~marl_gn.prediction.models.PREDICTOR_MODELS`,
``model_kwargs`` are its constructor arguments, ``meta`` holds what the model was trained for
(task, number of agents, target, the scale of its outputs). The control layer's GN embedding loads
these in ``frozen`` or ``finetune`` mode.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from marl_gn.prediction.models import build_model

FORMAT = "marl_gn.predictor/1"


def atomic_save(obj: Any, path: str | Path) -> Path:
    """``torch.save`` to a temporary file in the same folder, then rename: never a torn file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def save_predictor(
    path: str | Path,
    model: nn.Module,
    *,
    model_name: str,
    model_kwargs: Mapping[str, Any],
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Write a predictor checkpoint atomically.

    Args:
        path (str or Path): the file to write.
        model (nn.Module): the trained graph model; its ``state_dict`` is stored.
        model_name (str): its registry name (``gn``, ``in``, ``mlp``).
        model_kwargs (mapping): the constructor arguments that rebuild it (plain Python values).
        meta (mapping, optional): plain values describing the training (task, num_agents, ...).
    """
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    payload = {
        "format": FORMAT,
        "model_name": model_name,
        "model_kwargs": dict(model_kwargs),
        "state_dict": state,
        "meta": dict(meta or {}),
    }
    return atomic_save(payload, path)


def load_predictor(
    path: str | Path, map_location: str | torch.device = "cpu"
) -> tuple[nn.Module, dict[str, Any]]:
    """Load a predictor checkpoint with ``weights_only=True``.

    Returns:
        ``(model, info)``: the rebuilt graph model in eval mode, and a dict with ``model_name``,
        ``model_kwargs`` and ``meta``.

    Raises:
        ValueError: the file is not a predictor checkpoint, or names an unknown model.
    """
    payload = torch.load(path, map_location=map_location, weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{path} is not a marl_gn predictor checkpoint (format {FORMAT})")
    model = build_model(payload["model_name"], payload["model_kwargs"])
    model.load_state_dict(payload["state_dict"])
    model.eval()
    info = {k: payload[k] for k in ("model_name", "model_kwargs", "meta")}
    return model, info

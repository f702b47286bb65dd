"""Checkpoints of trained graph models (predictors): the weights and what rebuilds the model.

A checkpoint is a plain ``torch.save`` file that loads with ``torch.load(weights_only=True)``::

    {"format": "marl_gn.predictor/1", "model_name": "gn", "model_kwargs": {...},
     "state_dict": {...}, "meta": {...}}

``model_name`` picks the class from :data:`GRAPH_MODELS`, ``model_kwargs`` are its constructor
arguments, ``meta`` holds plain values describing the training (task, number of agents, target,
the ``scale`` of a state predictor's outputs and, for the recurrent ``gn`` model, the statistics
of its hidden node state under :data:`EMBEDDING_MEAN` and :data:`EMBEDDING_STD`).
``marl-gn predict`` writes them; the GN embedding of the control layer loads them in ``frozen`` or
``finetune`` mode. Checkpoints written before the statistics were stored still load; they only
lack those two entries.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from marl_gn.errors import FileFormatError, first_line
from marl_gn.graph.block import InteractionNetwork
from marl_gn.graph.mlp import MLPModel
from marl_gn.graph.module import GNModule
from marl_gn.io import atomic_save, load_torch_file

FORMAT = "marl_gn.predictor/1"
EMBEDDING_MEAN = "embedding_mean"
"""``meta`` entry: per-dimension mean ``[H]`` of a ``gn`` model's hidden node state (the
embedding ``E``) over its training data, a list of floats."""
EMBEDDING_STD = "embedding_std"
"""``meta`` entry: per-dimension standard deviation ``[H]`` of the same, a list of floats."""

GRAPH_MODELS: dict[str, type[nn.Module]] = {
    "gn": GNModule,
    "in": InteractionNetwork,
    "mlp": MLPModel,
}


def build_model(model_name: str, model_kwargs: Mapping[str, Any]) -> nn.Module:
    """Instantiate the model class named ``model_name`` in :data:`GRAPH_MODELS`."""
    if model_name not in GRAPH_MODELS:
        raise ValueError(f"unknown model {model_name!r} (allowed: {', '.join(GRAPH_MODELS)})")
    return GRAPH_MODELS[model_name](**model_kwargs)


def save_predictor(
    path: str | Path,
    model: nn.Module,
    *,
    model_name: str,
    model_kwargs: Mapping[str, Any],
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Write a checkpoint of a trained graph model atomically.

    Args:
        path (str or Path): the file to write.
        model (nn.Module): the trained model; its ``state_dict`` is stored.
        model_name (str): its name in :data:`GRAPH_MODELS` (``gn``, ``in``, ``mlp``).
        model_kwargs (mapping): the constructor arguments that rebuild it (plain Python values).
        meta (mapping, optional): plain values describing the training.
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
    """Load a checkpoint written by :func:`save_predictor`, with ``weights_only=True``.

    Returns:
        ``(model, info)``: the rebuilt model in eval mode, and a dict with ``model_name``,
        ``model_kwargs`` and ``meta``.

    Raises:
        MissingFileError: No file at ``path`` (a ``FileNotFoundError``).
        FileFormatError: The file is empty, truncated, not a predictor checkpoint, names an
            unknown model or holds weights that do not fit it (a ``ValueError``).
    """
    payload = load_torch_file(
        path, what="a marl_gn predictor checkpoint", format=FORMAT, map_location=map_location
    )
    try:
        model = build_model(payload["model_name"], payload["model_kwargs"])
        model.load_state_dict(payload["state_dict"])
    except (KeyError, TypeError, ValueError, RuntimeError) as err:
        raise FileFormatError(path, f"does not hold a usable model ({first_line(err)})") from None
    model.eval()
    info = {k: payload[k] for k in ("model_name", "model_kwargs", "meta")}
    return model, info

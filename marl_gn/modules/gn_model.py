"""The GN module behind the embedding: a new one (``joint``) or one loaded from a predictor
checkpoint (``frozen``, ``finetune``), as ``marl-gn predict`` writes them
(:mod:`marl_gn.graph.checkpoint`).

Example:
    >>> model = build_gn_model("joint", inputs="node_state_action")
    >>> model.in_features, model.hidden_size
    (9, 8)
"""

from __future__ import annotations

from pathlib import Path

from marl_gn import keys
from marl_gn.errors import FileFormatError
from marl_gn.graph import GNModule
from marl_gn.graph.checkpoint import load_predictor

EMBEDDING_MODES = ("joint", "frozen", "finetune")
EMBEDDING_INPUTS = ("node_state", "node_state_action")
"""What a new (``joint``) GN module reads per agent; a loaded one reads what it was trained on."""


def build_gn_model(
    mode: str,
    *,
    checkpoint: str | Path | None = None,
    inputs: str = "node_state",
    action_dim: int = 5,
    hidden_size: int = 8,
    hidden_features: int = 8,
    num_steps: int = 1,
    edge_in_features: int = 0,
) -> GNModule:
    """The GN module behind the embedding, fresh (``joint``) or from a predictor checkpoint.

    Args:
        mode (str): ``"joint"`` (new model, trained through the critic loss), ``"frozen"`` (loaded,
            parameters fixed) or ``"finetune"`` (loaded, trained through the critic loss).
        checkpoint (str | Path | None): Predictor checkpoint (``marl_gn.graph.checkpoint``)
            for ``frozen`` and ``finetune``; must hold a ``gn`` model on node states (4 numbers:
            an action predictor) or on node states and actions (``4 + action_dim``: a
            next-state predictor).
        inputs (str, default "node_state"): What a new model reads: ``node_state`` or
            ``node_state_action`` (:data:`EMBEDDING_INPUTS`).
        action_dim (int, default 5): The agents' action size (MPE: 5).
        hidden_size (int, default 8): ``H`` for a new model (the paper's 8).
        hidden_features (int, default 8): MLP width for a new model.
        num_steps (int, default 1): Message-passing steps for a new model.
        edge_in_features (int, default 0): Edge attributes of a new model
            (:data:`EDGE_FEATURES` with ``edge_features``).

    Returns:
        GNModule: In train mode, with ``requires_grad`` off in ``frozen`` mode.

    Raises:
        ValueError: Unknown mode, or no checkpoint for ``frozen``/``finetune``.
        MissingFileError, FileFormatError: The checkpoint is not there, does not load, or holds
            another model (:func:`~marl_gn.graph.load_predictor`).
    """
    if mode not in EMBEDDING_MODES:
        raise ValueError(f"embedding.mode: unknown mode {mode!r}; choose one of {EMBEDDING_MODES}")
    if inputs not in EMBEDDING_INPUTS:
        raise ValueError(f"embedding.inputs: unknown {inputs!r}; choose one of {EMBEDDING_INPUTS}")
    sizes = {
        "node_state": keys.NODE_STATE_DIM,
        "node_state_action": keys.NODE_STATE_DIM + action_dim,
    }
    if mode == "joint":
        model = GNModule(
            sizes[inputs],
            keys.NODE_STATE_DIM,
            hidden_size=hidden_size,
            hidden_features=hidden_features,
            num_steps=num_steps,
            edge_in_features=edge_in_features,
        )
        return model
    if checkpoint is None:
        raise ValueError(f"embedding.checkpoint: mode {mode!r} needs a predictor checkpoint")
    return load_gn_model(checkpoint, mode=mode, action_dim=action_dim)[0]


def load_gn_model(
    checkpoint: str | Path, *, mode: str = "frozen", action_dim: int = 5
) -> tuple[GNModule, dict]:
    """The GN module of a predictor checkpoint, and what the checkpoint says of it.

    Args:
        checkpoint (str | Path): As :func:`build_gn_model`'s.
        mode (str, default "frozen"): ``"frozen"`` (``requires_grad`` off) or ``"finetune"``.
        action_dim (int, default 5): The agents' action size.

    Returns:
        (GNModule, dict): The model in train mode, and the checkpoint's ``info``
        (:func:`~marl_gn.graph.load_predictor`: ``model_name``, ``model_kwargs``, ``meta``).

    Raises:
        ValueError: ``mode`` is not a loading mode.
        MissingFileError, FileFormatError: As :func:`build_gn_model`.
    """
    if mode not in ("frozen", "finetune"):
        raise ValueError(f"embedding.mode: {mode!r} does not load a checkpoint")
    sizes = (keys.NODE_STATE_DIM, keys.NODE_STATE_DIM + action_dim)
    model, info = load_predictor(checkpoint)
    if (
        not isinstance(model, GNModule)
        or model.in_features not in sizes
        or model.core.edge_in_features
    ):
        raise FileFormatError(
            checkpoint,
            f"holds a {info['model_name']!r} model with kwargs {info['model_kwargs']}; "
            f"control.embedding.checkpoint needs a 'gn' model on node states "
            f"({keys.NODE_STATE_DIM} numbers) or on node states and actions "
            f"({keys.NODE_STATE_DIM} + {action_dim}), without edge features",
        )
    model.train()
    model.requires_grad_(mode == "finetune")
    return model, info

"""The GN embedding of a recipe (``control.embedding``): its GN module, new or loaded, the map
of E the networks read (``normalize``) and the units of its decoder (``aux_weight``).

Example:
    >>> from marl_gn.config import load_recipe
    >>> e = load_recipe({}, ["control.embedding.normalize=layernorm"]).control.embedding
    >>> gn = build_embedding(e, {"agents": 3}, {5})
    >>> gn.normalize, gn.state_scale
    (EmbeddingNorm('layernorm', hidden_size=8), None)
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from marl_gn import keys
from marl_gn.config import RecipeError
from marl_gn.config.control import EmbeddingConfig
from marl_gn.graph.checkpoint import EMBEDDING_MEAN, EMBEDDING_STD
from marl_gn.modules import EmbeddingNorm, GNEmbedding, build_gn_model, load_gn_model
from marl_gn.modules.graphs import EDGE_FEATURES


def build_embedding(e: EmbeddingConfig, groups: dict[str, int], act_dims: set[int]) -> GNEmbedding:
    """The GN embedding of ``gn_maddpg`` over every agent of ``groups``.

    Args:
        e (EmbeddingConfig): The recipe's ``control.embedding``.
        groups (dict[str, int]): Group name to number of agents, in node order.
        act_dims (set[int]): The groups' action sizes.

    Returns:
        GNEmbedding: With the map of ``e.normalize`` and, for a loaded state predictor, its
        decoder's ``scale``.

    Raises:
        ValueError: Groups with different action sizes for ``inputs: node_state_action``.
        RecipeError: A k-NN graph with ``k`` of N or more; a ``normalize`` or ``aux_weight``
            the loaded checkpoint cannot serve (:func:`embedding_norm`, :func:`aux_scale`).
    """
    if len(act_dims) > 1 and e.inputs == "node_state_action":
        raise ValueError(f"embedding.inputs: the groups' action sizes differ ({act_dims})")
    meta = None  # a loaded checkpoint's: the scale of its outputs, the statistics of E
    if e.mode == "joint":
        model = build_gn_model(
            e.mode,
            inputs=e.inputs,
            action_dim=max(act_dims),
            hidden_size=e.hidden_size,
            hidden_features=e.hidden_features,
            num_steps=e.num_steps,
            edge_in_features=EDGE_FEATURES if e.edge_features else 0,
        )
    else:
        model, info = load_gn_model(e.checkpoint, mode=e.mode, action_dim=max(act_dims))
        meta = info["meta"]
    n = sum(groups.values())
    if e.graph == "knn" and e.k > n - 1:
        raise RecipeError(f"a k-NN graph of {n} agents has k <= {n - 1}", key="control.embedding.k")
    return GNEmbedding(
        model,
        groups,
        graph=e.graph,
        k=e.k if e.graph == "knn" else None,
        radius=e.radius if e.graph == "radius" else None,
        edge_features=e.edge_features,
        normalize=embedding_norm(e, model.hidden_size, meta),
        state_scale=aux_scale(e, model, meta, max(act_dims)),
    )


def embedding_norm(e: EmbeddingConfig, hidden_size: int, meta: dict | None) -> EmbeddingNorm | None:
    """The map of ``control.embedding.normalize`` for a GN module of ``hidden_size``.

    Args:
        e (EmbeddingConfig): The recipe's embedding settings.
        hidden_size (int): ``H`` of the GN module.
        meta (dict | None): The loaded checkpoint's ``meta``; ``None`` for a new module.

    Returns:
        EmbeddingNorm | None: ``None`` for ``none``.

    Raises:
        RecipeError: ``checkpoint`` with a checkpoint that holds no statistics of ``E`` (written
            before ``marl-gn predict`` stored them) or statistics of another size.
    """
    if e.normalize == "none":
        return None
    if e.normalize == "layernorm":
        return EmbeddingNorm("layernorm", hidden_size)
    meta = meta or {}
    if EMBEDDING_MEAN not in meta or EMBEDDING_STD not in meta:
        raise RecipeError(
            f"'checkpoint' needs the statistics of E that `marl-gn predict` stores in its "
            f"checkpoint, and {e.checkpoint} holds none (written before they were stored); run "
            f"`marl-gn predict` again, or use normalize: layernorm",
            key="control.embedding.normalize",
        )
    mean, std = (
        torch.tensor(meta[k], dtype=torch.float32) for k in (EMBEDDING_MEAN, EMBEDDING_STD)
    )
    if mean.shape != (hidden_size,) or std.shape != (hidden_size,) or not bool((std > 0).all()):
        raise RecipeError(
            f"{e.checkpoint} holds statistics of E of shapes {list(mean.shape)}, "
            f"{list(std.shape)} (std {std.tolist()}) for a GN module of hidden size {hidden_size}",
            key="control.embedding.normalize",
        )
    return EmbeddingNorm("checkpoint", hidden_size, mean=mean, std=std)


def aux_scale(
    e: EmbeddingConfig, model: nn.Module, meta: dict | None, act_dim: int
) -> Tensor | None:
    """The units of the GN decoder's state predictions, those of the auxiliary loss
    (``control.embedding.aux_weight``): a loaded state predictor's ``scale`` (its decoder
    predicts ``(s_{t+1} - s_t) / scale``); ``None`` for a new module (it learns the change
    itself) and for a loaded model that predicts no states.

    Raises:
        RecipeError: ``aux_weight > 0`` with a loaded model that is no state predictor of
            ``marl-gn predict`` (an action predictor's decoder predicts actions; a checkpoint
            without its ``scale`` does not say in which units its decoder predicts).
    """
    if meta is None:
        return None
    state = keys.NODE_STATE_DIM
    shapes = (model.in_features, model.out_features) == (state + act_dim, state)
    predicts_states = shapes and meta.get("target", "state") == "state"
    scale = meta.get("scale")
    known = isinstance(scale, list) and len(scale) == state
    if e.aux_weight > 0 and not predicts_states:
        raise RecipeError(
            f"predicts the change of the node states with the GN decoder, and {e.checkpoint} "
            f"holds an action predictor (a {model.in_features} -> {model.out_features} model, "
            f"target {meta.get('target')!r}): its decoder has no state target; use aux_weight 0",
            key="control.embedding.aux_weight",
        )
    if e.aux_weight > 0 and not known:
        raise RecipeError(
            f"needs the scale the state predictor was trained in, and {e.checkpoint} holds none "
            f"(not written by `marl-gn predict`); use aux_weight 0",
            key="control.embedding.aux_weight",
        )
    return torch.tensor(scale, dtype=torch.float32) if predicts_states and known else None

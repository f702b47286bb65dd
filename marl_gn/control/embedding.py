"""The GN embedding of a recipe (``control.embedding``): its GN module, new or loaded, the map
of E the networks read (``normalize``) and the units of its decoder (``aux_weight``), and whether
a loaded module fits the recipe (:func:`check_loaded_model`).

Example:
    >>> from marl_gn.config import load_recipe
    >>> e = load_recipe({}, ["control.embedding.normalize=layernorm"]).control.embedding
    >>> gn = build_embedding(e, {"agents": 3}, {5})
    >>> gn.normalize, gn.state_scale
    (EmbeddingNorm('layernorm', hidden_size=8), None)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor, nn

from marl_gn import keys
from marl_gn.config import RecipeError
from marl_gn.config.control import EmbeddingConfig
from marl_gn.config.schema import RecipeConfig
from marl_gn.envs.tasks import get_task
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
            inputs=e.inputs or "node_state",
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


SEMANTICS = {"pettingzoo": "mpe2", "torch": "mpe2", "vmas": "vmas"}
"""Each backend's simulator semantics: node states of one semantics mean the same (the torch
backend is mpe2's step for step), VMAS's are its own."""
TARGET_INPUTS = {"state": "node_state_action", "action": "node_state"}
"""What the GN module of a predictor of each target reads per agent."""


@dataclass(frozen=True)
class LoadedModel:
    """What a loaded GN embedding will be: its sizes and what its predictor was trained on.

    Attributes:
        source (str): Where it comes from, for messages (a checkpoint path, a stage's recipe).
        reads (str): What it reads per agent: ``node_state`` or ``node_state_action``.
        hidden_size (int): ``H``.
        hidden_features (int): Width of its MLPs.
        num_steps (int): Message-passing steps per time step.
        target (str | None): ``state`` or ``action``; ``None`` where not recorded.
        task, backend (str | None): Of its training data; ``None`` where not recorded.
        num_agents (int | None): Of its training data; ``None`` where not recorded.
    """

    source: str
    reads: str
    hidden_size: int
    hidden_features: int
    num_steps: int
    target: str | None = None
    task: str | None = None
    backend: str | None = None
    num_agents: int | None = None

    @classmethod
    def of_checkpoint(cls, path: str | Path, mode: str = "frozen") -> LoadedModel:
        """The model of a predictor checkpoint and its ``meta``.

        Raises:
            MissingFileError, FileFormatError: As :func:`~marl_gn.modules.load_gn_model`.
        """
        model, info = load_gn_model(path, mode=mode)
        meta = info["meta"]
        return cls(
            str(path),
            "node_state" if model.in_features == keys.NODE_STATE_DIM else "node_state_action",
            model.hidden_size,
            model.hidden_features,
            model.num_steps,
            target=meta.get("target"),
            task=meta.get("task"),
            backend=meta.get("backend"),
            num_agents=meta.get("num_agents"),
        )


def check_loaded_model(cfg: RecipeConfig, loaded: LoadedModel) -> list[str]:
    """Whether the GN module ``loaded`` can be the embedding of ``cfg`` as the recipe says.

    A loaded module keeps its sizes and inputs: ``control.embedding.hidden_size``,
    ``hidden_features`` and ``num_steps`` must be its own, and ``inputs`` null (what it reads)
    or what it reads. Its predictor must have been trained on the run's task and on node states
    of the same semantics (``pettingzoo`` and ``torch`` are both mpe2's), for a target whose
    inputs it has. What it reads (with ``inputs: null``), another number of agents (the GN module
    is size-agnostic), another backend of the same semantics and what its checkpoint does not
    record are honoured and returned as notes, for the run's ``recipe.yaml``.

    Args:
        cfg (RecipeConfig): A recipe whose ``control.embedding`` loads a module.
        loaded (LoadedModel): The module it loads.

    Returns:
        list[str]: One line per setting honoured differently, starting with the setting.

    Raises:
        RecipeError: A setting the loaded module cannot honour, naming it and what to set.

    Example:
        >>> from marl_gn.config import load_recipe
        >>> cfg = load_recipe("spread_paper", ["control.embedding.mode=frozen"])
        >>> state = LoadedModel("p.pt", "node_state_action", 8, 8, 1, "state", "simple_spread",
        ...                     "torch", 6)
        >>> notes = check_loaded_model(cfg, state)
        >>> notes[0]
        'control.embedding.inputs: node_state_action (p.pt is a state predictor)'
        >>> notes[1].split(" (")[0]
        'env.num_agents: p.pt was trained with 6 agents, this run has 3'
    """
    e, env, where = cfg.control.embedding, cfg.env, loaded.source
    for key in ("hidden_size", "hidden_features", "num_steps"):
        ours, theirs = getattr(e, key), getattr(loaded, key)
        if ours != theirs:
            raise RecipeError(
                f"{ours}, but the GN module of {where} has {key} {theirs} (a loaded module "
                f"keeps its sizes); set control.embedding.{key}={theirs}",
                key=f"control.embedding.{key}",
            )
    if loaded.task is not None and loaded.task != env.task:
        raise RecipeError(
            f"{where} predicts {loaded.task}, and this run's env.task is {env.task}; give a "
            f"predictor of {env.task}",
            key="control.embedding.checkpoint",
        )
    same = SEMANTICS.get(loaded.backend) == SEMANTICS[env.backend]
    if loaded.backend is not None and not same:
        raise RecipeError(
            f"{where} was trained on the {loaded.backend} backend, whose node states are not "
            f"those of this run's {env.backend}; give a predictor of env.backend {env.backend}",
            key="control.embedding.checkpoint",
        )
    if loaded.target is not None and TARGET_INPUTS.get(loaded.target) != loaded.reads:
        raise RecipeError(
            f"{where} holds a predictor of target {loaded.target!r} whose GN module reads "
            f"{loaded.reads}; the embedding needs a state predictor (node_state_action) or an "
            "action predictor (node_state) of `marl-gn predict`",
            key="control.embedding.checkpoint",
        )
    what = {"node_state_action": "a state", "node_state": "an action"}[loaded.reads]
    if e.inputs is not None and e.inputs != loaded.reads:
        raise RecipeError(
            f"{e.inputs}, but {where} is {what} predictor, whose GN module reads "
            f"{loaded.reads}; set control.embedding.inputs=null (what the module reads) or give "
            f"a predictor on {e.inputs}",
            key="control.embedding.inputs",
        )
    notes = []
    if e.inputs is None:
        notes.append(f"control.embedding.inputs: {loaded.reads} ({where} is {what} predictor)")
    if loaded.backend is not None and loaded.backend != env.backend:
        notes.append(
            f"env.backend: {where} was trained on {loaded.backend}, this run is on "
            f"{env.backend} (the same simulator semantics)"
        )
    n = env.num_agents if env.num_agents is not None else get_task(env.task).default_num_agents
    if loaded.num_agents is not None and n is not None and loaded.num_agents != n:
        notes.append(
            f"env.num_agents: {where} was trained with {loaded.num_agents} agents, this run has "
            f"{n} (the GN module is size-agnostic)"
        )
    fields = ("task", "backend", "target", "num_agents")
    unknown = [k for k in fields if getattr(loaded, k) is None]
    if unknown:
        notes.append(
            f"control.embedding.checkpoint: {where} does not record its {', '.join(unknown)} "
            "(not checked)"
        )
    return notes

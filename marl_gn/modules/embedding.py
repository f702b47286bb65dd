"""The GN embedding E as a TensorDict module: the recurrent GN module of Fig. 2 over all agents.

Every agent of every group is a node of one fully connected graph; its node state is
``(group, "node_state")`` = ``[vx, vy, x, y]``. One call is one time step of the GN module:

.. math::
    (y^t, h^t) = \\mathrm{GN}(x^t, h^{t-1}), \\qquad E_i^t = h_i^t

The hidden graph is carried in the TensorDict the way TorchRL carries RNN states: the module reads
``(group, "gn_hidden")`` (:math:`h^{t-1}`) and writes ``("next", group, "gn_hidden")``
(:math:`h^t`), the environment step moves it to the root for ``t + 1``, and
:func:`gn_hidden_primer` puts zeros there at every reset. Each replay-buffer transition therefore
holds the hidden graph it was computed from, and the critic recomputes :math:`E` from
``node_state`` and ``gn_hidden`` (with gradients in ``joint`` and ``finetune`` modes).

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> from marl_gn.graph import GNModule
    >>> gn = GNEmbedding(GNModule(4, 4), {"agents": 3})
    >>> td = TensorDict({("agents", "node_state"): torch.randn(2, 3, 4),
    ...                  ("agents", "gn_hidden"): torch.zeros(2, 3, 8)}, [2])
    >>> td = gn(td)
    >>> td["agents", "embedding"].shape
    torch.Size([2, 3, 8])
    >>> torch.equal(td["agents", "embedding"], td["next", "agents", "gn_hidden"])
    True
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer

from marl_gn import keys
from marl_gn.graph import GNModule
from marl_gn.graph.checkpoint import load_predictor
from marl_gn.modules import keys as mkeys

EMBEDDING_MODES = ("joint", "frozen", "finetune")


class GNEmbedding(TensorDictModuleBase):
    """Per-agent GN embedding ``E`` from every agent's node state, recurrent over time.

    Args:
        model (GNModule): The GN module; called ``out, hidden = model(x, hidden)``.
        groups (Mapping[str, int]): Group name to number of agents, in node order (all groups
            form one graph).

    Shapes:
        - reads ``(group, "node_state")``: ``[*B, N_g, 4]``; ``(group, "gn_hidden")``:
          ``[*B, N_g, H]``
        - writes ``(group, "embedding")`` and ``("next", group, "gn_hidden")``: ``[*B, N_g, H]``
    """

    def __init__(self, model: GNModule, groups: Mapping[str, int]) -> None:
        super().__init__()
        if not isinstance(getattr(model, "hidden_size", None), int):
            raise TypeError(
                f"GNEmbedding needs a model with a hidden graph (GNModule), got {model}"
            )
        self.model = model
        self.groups = dict(groups)
        self.hidden_size = model.hidden_size
        g = list(self.groups)
        self.in_keys = [keys.group_key(x, keys.NODE_STATE) for x in g] + [
            keys.group_key(x, mkeys.GN_HIDDEN) for x in g
        ]
        self.out_keys = [keys.group_key(x, mkeys.EMBEDDING) for x in g] + [
            (keys.NEXT, x, mkeys.GN_HIDDEN) for x in g
        ]

    def step(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """Run the GN module once on all agents.

        Returns:
            (Tensor, Tensor): Decoded outputs ``[*B, N_all, F_out]`` and hidden ``[*B, N_all, H]``.
        """
        g = list(self.groups)
        x = torch.cat([tensordict.get(keys.group_key(k, keys.NODE_STATE)) for k in g], dim=-2)
        h = torch.cat([tensordict.get(keys.group_key(k, mkeys.GN_HIDDEN)) for k in g], dim=-2)
        return self.model(x, h)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        _, hidden = self.step(tensordict)
        parts = hidden.split(list(self.groups.values()), dim=-2)
        for group, part in zip(self.groups, parts, strict=True):
            tensordict.set(keys.group_key(group, mkeys.EMBEDDING), part)
            tensordict.set((keys.NEXT, group, mkeys.GN_HIDDEN), part)
        return tensordict


def gn_hidden_primer(
    groups: Mapping[str, int], hidden_size: int, num_envs: int
) -> TensorDictPrimer:
    """Environment transform that writes a zero hidden graph at every (partial) reset.

    Args:
        groups (Mapping[str, int]): Group name to number of agents.
        hidden_size (int): ``H`` of the GN module.
        num_envs (int): The environment's batch size.

    Returns:
        TensorDictPrimer: Adds ``(group, "gn_hidden")`` ``[num_envs, N_g, H]`` to the specs.
    """
    spec = Composite(
        {
            g: Composite(
                {mkeys.GN_HIDDEN: Unbounded((num_envs, n, hidden_size))}, shape=(num_envs, n)
            )
            for g, n in groups.items()
        },
        shape=(num_envs,),
    )
    return TensorDictPrimer(spec, default_value=0.0, expand_specs=False, reset_key=keys.RESET)


def build_gn_model(
    mode: str,
    *,
    checkpoint: str | Path | None = None,
    hidden_size: int = 8,
    hidden_features: int = 8,
    num_steps: int = 1,
) -> GNModule:
    """The GN module behind the embedding, fresh (``joint``) or from a predictor checkpoint.

    Args:
        mode (str): ``"joint"`` (new model, trained through the critic loss), ``"frozen"`` (loaded,
            parameters fixed) or ``"finetune"`` (loaded, trained through the critic loss).
        checkpoint (str | Path | None): Predictor checkpoint (``marl_gn.graph.checkpoint``)
            for ``frozen`` and ``finetune``; must hold a ``gn`` model on 4-number node states.
        hidden_size (int, default 8): ``H`` for a new model (the paper's 8).
        hidden_features (int, default 8): MLP width for a new model.
        num_steps (int, default 1): Message-passing steps for a new model.

    Returns:
        GNModule: In train mode, with ``requires_grad`` off in ``frozen`` mode.

    Raises:
        ValueError: Unknown mode, a missing checkpoint, or a checkpoint of another model.
    """
    if mode not in EMBEDDING_MODES:
        raise ValueError(f"embedding.mode: unknown mode {mode!r}; choose one of {EMBEDDING_MODES}")
    if mode == "joint":
        model = GNModule(
            keys.NODE_STATE_DIM,
            keys.NODE_STATE_DIM,
            hidden_size=hidden_size,
            hidden_features=hidden_features,
            num_steps=num_steps,
        )
        return model
    if checkpoint is None:
        raise ValueError(f"embedding.checkpoint: mode {mode!r} needs a predictor checkpoint")
    model, info = load_predictor(checkpoint)
    if (
        not isinstance(model, GNModule)
        or model.in_features != keys.NODE_STATE_DIM
        or model.core.edge_in_features
    ):
        raise ValueError(
            f"embedding.checkpoint: {checkpoint} holds a {info['model_name']!r} model with "
            f"kwargs {info['model_kwargs']}; the embedding needs a 'gn' model on node states "
            f"of {keys.NODE_STATE_DIM} numbers, without edge features"
        )
    model.train()
    model.requires_grad_(mode == "finetune")
    return model

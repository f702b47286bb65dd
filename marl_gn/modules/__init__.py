"""TensorDict modules for multi-agent DDPG with Graph Networks, importable into any TorchRL code.

* :func:`make_actor`: deterministic per-agent actors (:class:`TanhBounds`: TorchRL's ``TanhDelta``
  sample onto the action bounds).
* :class:`MultiAgentStackedMLP`: TorchRL's ``MultiAgentMLP`` with per-agent weights run as batched
  matrix products; :class:`WithAgentId` appends each agent's one-hot index to its input.
* :func:`make_exploration`: annealed additive Gaussian or Ornstein-Uhlenbeck noise.
* :class:`GNEmbedding`: the recurrent GN module over all agents, writing the embedding ``E``;
  :func:`gn_hidden_primer` carries its hidden graph across steps and :func:`detach_embedding`
  lets a policy read it without training it; :func:`build_gn_model` makes or
  loads the GN module (``joint``, ``frozen``, ``finetune``), :func:`load_gn_model` loads it with
  its checkpoint's metadata; :class:`EmbeddingNorm` maps E to the networks' scale.
* :class:`LocalObservation`: a fixed-size local observation (own state, nearest landmarks and
  teammates), so that a shared policy runs at any number of agents.
* :class:`EntityEncoder`: each agent's scene (itself, landmarks, other agents) as a set of
  entities, encoded by a permutation-invariant block (attention or a GN step) to a fixed size.
* :func:`make_critic`: per-agent Q networks with the three views ``ddpg``, ``maddpg``,
  ``gn_maddpg`` (:class:`CriticView`), each a :class:`CriticInput` declaration in
  :data:`CRITIC_VIEWS` (:func:`register_critic_view` adds one); :func:`make_critic_head`: one
  more Q head on the same input (TD3's twin critic).
* :class:`DynamicsModel`: a next-state model on every agent's node state and action (a
  :class:`Predictor`: GN module, Interaction Network or MLP), the world model of value expansion.

See ``docs/control.md``.
"""

from marl_gn.modules.actor import (
    Concat,
    ConcatNormalized,
    MultiAgentStackedMLP,
    TanhBounds,
    WithAgentId,
    agent_bounds,
    agent_mlp,
    make_actor,
)
from marl_gn.modules.critic import (
    CRITIC_VIEWS,
    CriticInput,
    CriticView,
    EmbeddingInput,
    JointInput,
    OwnInput,
    critic_input_size,
    critic_view,
    make_critic,
    make_critic_head,
    register_critic_view,
)
from marl_gn.modules.dynamics import DynamicsModel, Predictor, model_kwargs
from marl_gn.modules.embedding import GNEmbedding, detach_embedding, gn_hidden_primer
from marl_gn.modules.embedding_norm import EMBEDDING_NORMS, EmbeddingNorm
from marl_gn.modules.entity import (
    ENTITY_BLOCKS,
    EntityEncoder,
    EntitySetEncoder,
    entity_features,
    entity_observation,
)
from marl_gn.modules.exploration import EXPLORATION_KINDS, make_exploration
from marl_gn.modules.gn_model import EMBEDDING_MODES, build_gn_model, load_gn_model
from marl_gn.modules.local_obs import LocalObservation, local_observation, local_observation_size

__all__ = [
    "CRITIC_VIEWS",
    "EMBEDDING_MODES",
    "EMBEDDING_NORMS",
    "ENTITY_BLOCKS",
    "EXPLORATION_KINDS",
    "Concat",
    "ConcatNormalized",
    "CriticInput",
    "CriticView",
    "DynamicsModel",
    "EmbeddingInput",
    "EmbeddingNorm",
    "EntityEncoder",
    "EntitySetEncoder",
    "GNEmbedding",
    "JointInput",
    "LocalObservation",
    "MultiAgentStackedMLP",
    "OwnInput",
    "Predictor",
    "TanhBounds",
    "WithAgentId",
    "agent_bounds",
    "agent_mlp",
    "build_gn_model",
    "critic_input_size",
    "critic_view",
    "detach_embedding",
    "entity_features",
    "entity_observation",
    "gn_hidden_primer",
    "load_gn_model",
    "local_observation",
    "local_observation_size",
    "make_actor",
    "make_critic",
    "make_critic_head",
    "make_exploration",
    "model_kwargs",
    "register_critic_view",
]

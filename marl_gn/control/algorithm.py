"""One multi-agent DDPG algorithm with three critic views: the builder of its learner.

:func:`build_algorithm` turns a recipe (its ``control`` section) and an environment into a
:class:`~marl_gn.control.learner.MultiAgentDDPG`: for every group an actor, a critic (the view
that the algorithm's declaration names, :mod:`marl_gn.config.algorithms`), a TorchRL ``DDPGLoss``
with target actor and critic, a ``SoftUpdate`` and an exploration module, plus the shared GN
embedding where the declaration has one. Nothing else differs between the algorithms.
``control.td3`` adds a twin critic head and target smoothing to the losses
(:mod:`marl_gn.control.td3`) and delays the actor updates
(:meth:`~marl_gn.control.learner.MultiAgentDDPG.actor_update_due`).

Example:
    >>> from marl_gn.config import load_recipe
    >>> from marl_gn.envs import make_env
    >>> cfg = load_recipe({}, ["control.algorithm=gn_maddpg"])
    >>> algo = build_algorithm(cfg, make_env("simple_spread", num_agents=3, num_envs=2, seed=0))
    >>> algo.groups, algo.embedding.hidden_size
    ({'agents': 3}, 8)
"""

from __future__ import annotations

from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.objectives import DDPGLoss, ValueEstimators

from marl_gn import keys
from marl_gn.compat import FlatSoftUpdate
from marl_gn.config import RecipeConfig
from marl_gn.config.algorithms import Algorithm, algorithm_spec
from marl_gn.control.contract import check_keys
from marl_gn.control.embedding import build_embedding
from marl_gn.control.expansion import build_dynamics
from marl_gn.control.learner import MultiAgentDDPG
from marl_gn.control.losses import OwnActionDDPGLoss
from marl_gn.control.returns import ReturnScale
from marl_gn.control.td3 import OwnActionTD3Loss, TargetSmoothing, TD3DDPGLoss, td3_parts
from marl_gn.modules import (
    CriticInput,
    EntityEncoder,
    LocalObservation,
    critic_view,
    detach_embedding,
    entity_observation,
    make_actor,
    make_critic,
    make_exploration,
)
from marl_gn.modules import keys as mkeys

__all__ = [
    "FlatSoftUpdate",
    "MultiAgentDDPG",
    "build_algorithm",
    "declared_view",
    "entity_encoder",
    "group_dims",
    "make_group_loss",
]


def group_dims(env) -> dict[str, tuple[int, int, int]]:
    """``(n_agents, obs_dim, act_dim)`` of every group of ``env``, in group order."""
    dims = {}
    for g, idx in env.group_map.items():
        obs = env.observation_spec[g, keys.OBSERVATION].shape[-1]
        act = env.action_spec[g, keys.ACTION].shape[-1]
        dims[g] = (len(idx), obs, act)
    return dims


def entity_encoder(cfg, group: str, out_key: str = mkeys.ENTITY_EMBEDDING) -> EntityEncoder:
    """A new entity encoder of ``group`` with the sizes of ``cfg.entity`` (a ``ControlConfig``)."""
    e = cfg.entity
    return EntityEncoder(
        group,
        out_features=e.size,
        hidden_features=e.hidden_features,
        landmarks=e.landmarks,
        agents=e.agents,
        block=e.block,
        out_key=out_key,
    )


def build_algorithm(recipe: RecipeConfig, env) -> MultiAgentDDPG:
    """Build the learner of ``control.algorithm``'s declaration on ``env``'s groups and specs.

    Reads top to bottom: the declaration and its critic view, the GN embedding where the
    algorithm has one, every group's actor, critic, loss and noise (in group order: each part
    draws from the seeded random streams as it is built), the dynamics model, and the check
    that every key a module reads is one the data holds
    (:func:`~marl_gn.control.contract.check_keys`).

    Args:
        recipe (RecipeConfig): The recipe; its ``control`` section is read.
        env (EnvBase): An environment from :func:`marl_gn.envs.make_env` (only specs are read).

    Returns:
        MultiAgentDDPG: Untrained networks with targets equal to them.

    Raises:
        KeyError: An algorithm that is not registered.
        ValueError: A declaration whose view is not registered or disagrees with it, or a key
            that a module reads and nothing writes (naming both).
    """
    cfg = recipe.control
    spec = algorithm_spec(cfg.algorithm)
    view = declared_view(spec)
    dims = group_dims(env)
    groups = {g: n for g, (n, _, _) in dims.items()}
    embedding = None
    if spec.has_embedding:
        embedding = build_embedding(cfg.embedding, groups, {a for _, _, a in dims.values()})
    net = {"num_cells": cfg.network.num_cells, "depth": cfg.network.depth}
    net.update(layer_norm=cfg.network.layer_norm, agent_id=cfg.agent_id)
    actors, losses, noise = {}, {}, {}
    for g in dims:
        actors[g], actor_net = _actor(cfg, env, g, dims[g], embedding, net)
        critic, critic_dims = _critic(cfg, view, g, dims, embedding, net)
        hidden = embedding.hidden_size if embedding is not None else 0
        leaf = env.action_spec[g, keys.ACTION]
        td3 = td3_parts(cfg, view, g, critic_dims, leaf, hidden, net)
        own = cfg.actor_update == "own"
        losses[g] = make_group_loss(actor_net, critic, g, gamma=cfg.gamma, own=own, **td3)
        noise[g] = _exploration(cfg, env, g)
    dynamics, expansion = build_dynamics(recipe, groups, max(a for _, _, a in dims.values()))
    algo = MultiAgentDDPG(
        groups,
        actors,
        losses,
        noise,
        embedding,
        cfg.tau,
        cfg.td3.policy_delay,
        dynamics,
        expansion,
        spec=spec,
        return_scale=ReturnScale(groups, gamma=cfg.gamma) if cfg.return_norm == "running" else None,
    )
    check_keys(algo, env)
    if cfg.compile:
        algo.compile_losses()
    return algo


def declared_view(spec: Algorithm) -> CriticInput:
    """The critic view that ``spec`` names, checked against its capabilities.

    Raises:
        ValueError: The view is not registered, or reads the GN embedding where the algorithm
            has none (or the other way round).
    """
    view = critic_view(spec.critic_view)
    if view.reads_embedding != spec.has_embedding:
        reads = "reads" if view.reads_embedding else "does not read"
        has = "has one" if spec.has_embedding else "has none"
        raise ValueError(
            f"algorithm {spec.name!r}: its critic view {view.name!r} {reads} the GN embedding, "
            f"and the algorithm {has} (has_embedding={spec.has_embedding})"
        )
    return view


def _actor(cfg, env, group: str, dims: tuple[int, int, int], embedding, net: dict):
    """The actor of ``group`` (with the local view or entity encoder of ``policy_obs``), and
    the actor network its loss trains (with the GN embedding in front when the policy reads
    ``E_t``)."""
    n, obs_dim, _ = dims
    sees_e = embedding is not None and cfg.policy_sees_embedding
    # an embedding on actions is computed after them: the policy reads h^{t-1} instead of E_t
    after = embedding is not None and embedding.with_action
    local, obs_key = None, None
    if cfg.policy_obs == "local":
        local = LocalObservation(
            group, landmarks=cfg.local_obs.landmarks, agents=cfg.local_obs.agents
        )
        obs_dim, obs_key = local.size, mkeys.LOCAL_OBSERVATION
    elif cfg.policy_obs == "entity":
        encoder = entity_encoder(cfg, group)
        local = entity_observation(encoder)
        obs_dim, obs_key = keys.NODE_STATE_DIM + encoder.size, mkeys.ENTITY_OBSERVATION
    actor = make_actor(
        group,
        obs_dim=obs_dim,
        obs_key=obs_key,
        action_spec=env.action_spec[group, keys.ACTION],
        n_agents=n,
        share_params=cfg.share_params,
        embedding_dim=embedding.hidden_size if sees_e else 0,
        embedding_key=mkeys.GN_HIDDEN if after else mkeys.EMBEDDING,
        embedding_norm=embedding.normalize if sees_e and after else None,
        action=cfg.action,
        **net,
    )
    actor = TensorDictSequential(local, actor) if local is not None else actor
    if sees_e and not after:
        return actor, TensorDictSequential(embedding, detach_embedding(group), actor)
    return actor, actor


def _critic(cfg, view: CriticInput, group: str, dims: dict, embedding, net: dict):
    """The critic of ``group`` under ``view`` (with its own entity encoder of
    ``critic_obs: entity``), and the ``dims`` its twin head sees."""
    critic_dims, encoder = dims, None
    if cfg.critic_obs == "entity":  # the encoding stands for o_i (and the twin reads it too)
        encoder = entity_encoder(cfg, group, out_key=mkeys.CRITIC_ENTITY_EMBEDDING)
    if cfg.critic_obs == "local":  # the local view stands for o_i, as for the policy
        encoder = LocalObservation(
            group, landmarks=cfg.local_obs.landmarks, agents=cfg.local_obs.agents
        )
    if encoder is not None:
        critic_dims = {group: (dims[group][0], encoder.size, dims[group][2])}
    critic = make_critic(
        view,
        group,
        dims=dims,
        share_params=cfg.share_params,
        embedding=embedding,
        encoder=encoder,
        **net,
    )
    return critic, critic_dims


def _exploration(cfg, env, group: str) -> nn.Module:
    """The exploration noise of ``group`` (``control.exploration``), annealed per batch."""
    x = cfg.exploration
    return make_exploration(
        x.kind,
        env.action_spec,
        group,
        sigma_init=x.sigma_init,
        sigma_end=x.sigma_end,
        annealing_frames=max(1, x.annealing_frames // cfg.frames_per_batch),
    )


def make_group_loss(
    actor_network: TensorDictModuleBase,
    value_network: TensorDictModuleBase,
    group: str,
    *,
    gamma: float,
    own: bool,
    twin: TensorDictModule | None = None,
    smoothing: TargetSmoothing | None = None,
) -> DDPGLoss:
    """The loss of one group: TorchRL's ``DDPGLoss`` (``own``: :class:`OwnActionDDPGLoss`), or
    with a twin critic or target smoothing (``control.td3``) their TD3 subclasses; the group's
    keys set, a TD(0) estimator, targets of actor and critic, no reduction.

    Args:
        actor_network (TensorDictModuleBase): The actor (and the GN embedding it reads).
        value_network (TensorDictModuleBase): The critic ``Q_1``.
        group (str): The group.
        gamma (float): Discount.
        own (bool): openai/maddpg's actor update (``control.actor_update: own``).
        twin (TensorDictModule | None): TD3's second Q head.
        smoothing (TargetSmoothing | None): TD3's target policy smoothing.

    Returns:
        DDPGLoss: The loss (``reduction="none"``: the update reduces, with importance weights
        under prioritized replay).
    """
    td3 = {k: v for k, v in (("twin", twin), ("smoothing", smoothing)) if v is not None}
    if td3:
        cls = OwnActionTD3Loss if own else TD3DDPGLoss
    else:
        cls = OwnActionDDPGLoss if own else DDPGLoss
    loss = cls(
        actor_network,
        value_network,
        delay_actor=True,
        delay_value=True,
        reduction="none",
        use_prioritized_weights=False,
        **({"group": group} if own else {}),
        **td3,
    )
    loss.set_keys(
        state_action_value=keys.group_key(group, mkeys.STATE_ACTION_VALUE),
        reward=keys.group_key(group, keys.REWARD),
        done=keys.group_key(group, keys.DONE),
        terminated=keys.group_key(group, keys.TERMINATED),
        priority=keys.group_key(group, mkeys.TD_ERROR),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
    # n-step transitions (control.n_step) discount Q' by gamma ** steps, per agent
    loss.value_estimator.set_keys(steps_to_next_obs=keys.group_key(group, mkeys.STEPS_TO_NEXT_OBS))
    return loss

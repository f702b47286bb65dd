"""One multi-agent DDPG algorithm with three critic views: the learner object and its builder.

:func:`build_algorithm` turns a recipe (its ``control`` section) and an environment into a
:class:`MultiAgentDDPG`: for every group an actor, a critic (view ``ddpg``, ``maddpg`` or
``gn_maddpg``), a TorchRL ``DDPGLoss`` with target actor and critic, a ``SoftUpdate`` and an
exploration module, plus the shared GN embedding for ``gn_maddpg``. Nothing else differs between
the three algorithms. ``control.td3`` adds a twin critic head and target smoothing to the losses
(:mod:`marl_gn.control.td3`) and delays the actor updates (:meth:`MultiAgentDDPG.actor_update_due`).

Example:
    >>> from marl_gn.config import load_recipe
    >>> from marl_gn.envs import make_env
    >>> cfg = load_recipe({}, ["control.algorithm=gn_maddpg"])
    >>> algo = build_algorithm(cfg, make_env("simple_spread", num_agents=3, num_envs=2, seed=0))
    >>> algo.groups, algo.embedding.hidden_size
    ({'agents': 3}, 8)
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import Tensor, nn
from torchrl.objectives import DDPGLoss, SoftUpdate, ValueEstimators

from marl_gn import keys
from marl_gn.config import RecipeConfig
from marl_gn.control.embedding import build_embedding
from marl_gn.control.expansion import ValueExpansion, build_dynamics
from marl_gn.control.losses import OwnActionDDPGLoss
from marl_gn.control.td3 import OwnActionTD3Loss, TargetSmoothing, TD3DDPGLoss, td3_parts
from marl_gn.modules import (
    DynamicsModel,
    EntityEncoder,
    GNEmbedding,
    LocalObservation,
    detach_embedding,
    entity_observation,
    make_actor,
    make_critic,
    make_exploration,
)
from marl_gn.modules import keys as mkeys


class FlatSoftUpdate(SoftUpdate):
    """TorchRL's ``SoftUpdate`` that moves the targets with one ``torch._foreach_lerp_`` over
    the parameter leaves.

    ``SoftUpdate`` lerps ``target.data`` towards ``source.data`` as TensorDicts, which builds and
    locks two new TensorDicts per network on every step (about 1 ms of a 20 ms update at N = 3).
    The same ``lerp`` over the same leaves, the same numbers bit for bit; the checks and the
    state of ``SoftUpdate`` are unchanged.
    """

    _orders_checked = False  # the lerp pairs the leaves by position: checked on the first step

    def _step(self, p_source, p_target) -> None:
        if not isinstance(p_source, TensorDictBase):
            return super()._step(p_source, p_target)
        if not self._orders_checked:
            if list(p_source.keys(True, True)) != list(p_target.keys(True, True)):
                raise RuntimeError("soft update: online and target parameters differ in order")
            self._orders_checked = True
        sources = [x.data for x in p_source.values(True, True)]
        targets = [x.data for x in p_target.values(True, True)]
        torch._foreach_lerp_(targets, sources, 1 - self.eps)


class MultiAgentDDPG(nn.Module):
    """Actors, critics, target networks, losses and noise of every group; one ``state_dict``.

    Args:
        groups (dict[str, int]): Group name to number of agents.
        actors (dict[str, TensorDictSequential]): Per group, the actor on ``o_i`` (and ``E_i``).
        losses (dict[str, DDPGLoss]): Per group, the loss holding actor, critic and targets.
        explorations (dict[str, nn.Module]): Per group, the exploration noise.
        embedding (GNEmbedding | None): The GN embedding of ``gn_maddpg``.
        tau (float): Soft-update rate of the targets.
        dynamics (DynamicsModel | None): The learnt dynamics model of ``control.model``.
        expansion (ValueExpansion | None): The critics' imagined targets (``control.model``).
        policy_delay (int, default 1): TD3's delayed policy updates: the actors and the targets
            move on every ``policy_delay``-th update. Above 1 the updates are counted in the
            buffer ``update_count`` (in the ``state_dict``, so a resumed run keeps the phase).

    Attributes:
        policy (TensorDictSequential): Deterministic policy of every group (embedding first).
        collector_policy (TensorDictSequential): ``policy`` followed by the noise.
    """

    def __init__(
        self,
        groups: dict[str, int],
        actors: dict[str, TensorDictSequential],
        losses: dict[str, DDPGLoss],
        explorations: dict[str, nn.Module],
        embedding: GNEmbedding | None,
        tau: float,
        policy_delay: int = 1,
        dynamics: DynamicsModel | None = None,
        expansion: ValueExpansion | None = None,
    ) -> None:
        super().__init__()
        if policy_delay < 1:
            raise ValueError(f"td3.policy_delay: must be at least 1, got {policy_delay}")
        self.policy_delay = policy_delay
        if policy_delay > 1:  # only then: the state_dict of a DDPG learner stays as it was
            self.register_buffer("update_count", torch.zeros((), dtype=torch.long))
        self.groups = dict(groups)
        self.actors = nn.ModuleDict(actors)
        self.losses = nn.ModuleDict(losses)
        self.explorations = nn.ModuleDict(explorations)
        self.embedding = embedding
        self.dynamics, self.expansion = dynamics, expansion
        self.updaters = {g: FlatSoftUpdate(loss, tau=tau) for g, loss in losses.items()}
        self._compiled: dict[str, Callable] | None = None
        # E_t from node states comes before the actors; from node states and the executed
        # actions (noise included), after them
        with_action = embedding is not None and embedding.with_action
        first = [embedding] if embedding is not None and not with_action else []
        last = [embedding] if with_action else []
        self.policy = TensorDictSequential(*first, *actors.values(), *last)
        if with_action:
            self.collector_policy = TensorDictSequential(
                *actors.values(), *explorations.values(), *last
            )
        else:
            self.collector_policy = TensorDictSequential(self.policy, *explorations.values())

    def replay_exclude(self) -> list[tuple[str, ...]]:
        """Keys of a collected step that the replay buffer does not store: what the update
        recomputes (the policy's outputs other than the action and the next hidden graph) and
        what it never reads (episode returns, task metrics)."""
        out = [k for k in self.collector_policy.out_keys if k[0] != keys.NEXT]
        derived = [k for k in out if k[-1] != keys.ACTION]
        for g in self.groups:
            derived += [(g, keys.EPISODE_REWARD), (keys.NEXT, g, keys.EPISODE_REWARD)]
        return [*derived, (keys.METRICS,), (keys.NEXT, keys.METRICS)]

    def shared_passes(self) -> AbstractContextManager:
        """Context of one update in which equal GN-embedding calls share one pass
        (:meth:`GNEmbedding.shared_passes`); a no-op without an embedding or when compiled."""
        if self.embedding is None or self._compiled is not None:
            return nullcontext()
        return self.embedding.shared_passes()

    def compile_losses(self, **kwargs) -> None:
        """``torch.compile`` every group's loss (``kwargs`` go to it); :meth:`loss_fns` then
        returns the compiled ones. The modules, their parameters and ``state_dict`` stay as
        they are."""
        self._compiled = {g: torch.compile(loss, **kwargs) for g, loss in self.losses.items()}

    def loss_fns(self) -> dict[str, Callable[[TensorDictBase], TensorDictBase]]:
        """Every group's loss as the update calls it: compiled after :meth:`compile_losses`."""
        return dict(self.losses) if self._compiled is None else dict(self._compiled)

    def actor_update_due(self) -> bool:
        """Whether the next update trains the actors and moves the targets: every update, or
        with TD3's ``policy_delay`` d the d-th, 2d-th... (counting from 1)."""
        if self.policy_delay == 1:
            return True
        return (int(self.update_count) + 1) % self.policy_delay == 0

    def count_update(self) -> None:
        """Count one update made (for :meth:`actor_update_due`)."""
        if self.policy_delay > 1:
            self.update_count += 1

    def embedding_parameters(self) -> list[nn.Parameter]:
        """Trainable parameters of the GN embedding (empty without one, or when frozen)."""
        if self.embedding is None:
            return []
        return [p for p in self.embedding.parameters() if p.requires_grad]

    def actor_parameters(self, group: str) -> list[nn.Parameter]:
        """Trainable actor parameters of ``group`` (the GN embedding excluded)."""
        return [p for p in self.actors[group].parameters() if p.requires_grad]

    def critic_parameters(self, group: str) -> list[nn.Parameter]:
        """Trainable critic parameters of ``group`` (the GN embedding excluded; TD3's twin
        critic included)."""
        shared = {id(p) for p in self.embedding_parameters()}
        loss = self.losses[group]
        if isinstance(loss, TD3DDPGLoss):
            params = loss.critic_params()
        else:
            params = loss.value_network_params.values(True, True)
        return [p for p in params if p.requires_grad and id(p) not in shared]

    def actor_param(self, group: str, batch: TensorDictBase) -> Tensor:
        """Pre-tanh actor output of ``group`` on ``batch`` (E detached), ``[*B, N, act]``."""
        td = batch.select(*self.losses[group].actor_network.in_keys, strict=False).detach()
        return self.losses[group].actor_network(td).get(keys.group_key(group, mkeys.ACTOR_PARAM))

    def write_next_target_actions(self, batch: TensorDictBase) -> None:
        """Target actions of every group at ``t + 1``, for critics that see other groups.

        With one group the value estimator's target actor writes them; with several, a MADDPG
        critic of group ``g`` also needs the target actions of the other groups. With TD3's
        target smoothing they are smoothed here once per update; each group's loss then draws
        the noise of its own group's target action anew.
        """
        nxt = batch.get(keys.NEXT)
        with torch.no_grad():
            for loss in self.losses.values():
                if isinstance(loss, TD3DDPGLoss):
                    loss.target_actions(nxt)
                    continue
                with loss.target_actor_network_params.to_module(loss.actor_network):
                    loss.actor_network(nxt)

    def soft_update(self) -> None:
        """Move every target network by ``tau`` towards its online network."""
        for updater in self.updaters.values():
            updater.step()

    def step_exploration(self, steps: int = 1) -> None:
        """Anneal every exploration module by ``steps``."""
        for module in self.explorations.values():
            module.step(steps)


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
    """Build the learner for ``control.algorithm`` on ``env``'s groups and specs.

    Args:
        recipe (RecipeConfig): The recipe; its ``control`` section is read.
        env (EnvBase): An environment from :func:`marl_gn.envs.make_env` (only specs are read).

    Returns:
        MultiAgentDDPG: Untrained networks with targets equal to them.
    """
    cfg = recipe.control
    dims = group_dims(env)
    groups = {g: n for g, (n, _, _) in dims.items()}
    gn = cfg.algorithm == "gn_maddpg"
    embedding = None
    if gn:
        embedding = build_embedding(cfg.embedding, groups, {a for _, _, a in dims.values()})
    sees_e = gn and cfg.policy_sees_embedding
    # an embedding on actions is computed after them: the policy reads h^{t-1} instead of E_t
    after = embedding is not None and embedding.with_action
    net = {"num_cells": cfg.network.num_cells, "depth": cfg.network.depth}
    net.update(layer_norm=cfg.network.layer_norm, agent_id=cfg.agent_id)
    actors, losses, noise = {}, {}, {}
    for g, (n, obs_dim, _) in dims.items():
        leaf = env.action_spec[g, keys.ACTION]
        local, obs_key = None, None
        if cfg.policy_obs == "local":
            local = LocalObservation(
                g, landmarks=cfg.local_obs.landmarks, agents=cfg.local_obs.agents
            )
            obs_dim, obs_key = local.size, mkeys.LOCAL_OBSERVATION
        elif cfg.policy_obs == "entity":
            encoder = entity_encoder(cfg, g)
            local = entity_observation(encoder)
            obs_dim, obs_key = keys.NODE_STATE_DIM + encoder.size, mkeys.ENTITY_OBSERVATION
        actor = make_actor(
            g,
            obs_dim=obs_dim,
            obs_key=obs_key,
            action_spec=leaf,
            n_agents=n,
            share_params=cfg.share_params,
            embedding_dim=embedding.hidden_size if sees_e else 0,
            embedding_key=mkeys.GN_HIDDEN if after else mkeys.EMBEDDING,
            embedding_norm=embedding.normalize if sees_e and after else None,
            action=cfg.action,
            **net,
        )
        actors[g] = TensorDictSequential(local, actor) if local is not None else actor
        actor_net = actors[g]
        if sees_e and not after:
            actor_net = TensorDictSequential(embedding, detach_embedding(g), actors[g])
        critic_dims, encoder = dims, None
        if cfg.critic_obs == "entity":  # the encoding stands for o_i (and the twin reads it too)
            encoder = entity_encoder(cfg, g, out_key=mkeys.CRITIC_ENTITY_EMBEDDING)
            critic_dims = {g: (n, encoder.size, dims[g][2])}
        critic = make_critic(
            cfg.algorithm,
            g,
            dims=dims,
            share_params=cfg.share_params,
            embedding=embedding,
            encoder=encoder,
            **net,
        )
        td3 = td3_parts(cfg, g, critic_dims, leaf, embedding.hidden_size if gn else 0, net)
        own = cfg.actor_update == "own"
        losses[g] = make_group_loss(actor_net, critic, g, gamma=cfg.gamma, own=own, **td3)
        x = cfg.exploration
        noise[g] = make_exploration(
            x.kind,
            env.action_spec,
            g,
            sigma_init=x.sigma_init,
            sigma_end=x.sigma_end,
            annealing_frames=max(1, x.annealing_frames // cfg.frames_per_batch),
        )
    dynamics, expansion = build_dynamics(recipe, groups, max(a for _, _, a in dims.values()))
    algo = MultiAgentDDPG(
        groups, actors, losses, noise, embedding, cfg.tau, cfg.td3.policy_delay, dynamics, expansion
    )
    if cfg.compile:
        algo.compile_losses()
    return algo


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

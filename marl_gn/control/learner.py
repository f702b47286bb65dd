"""The learner of the DDPG family: every group's actor, critic, targets, loss and noise.

:class:`MultiAgentDDPG` is what :func:`~marl_gn.control.algorithm.build_algorithm` returns and the
update (:func:`~marl_gn.control.update.update_step`) trains: one ``state_dict``, the policies the
collector and the evaluator run, and the questions the update asks of the algorithm (is an actor
update due, which parameters each optimizer holds, do the targets need every group's target
action), answered from the declaration (:class:`~marl_gn.config.algorithms.Algorithm`) and the
critics' views, never from the algorithm's name.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, ExitStack, contextmanager, nullcontext

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torch import Tensor, nn
from torchrl.objectives import DDPGLoss

from marl_gn import keys
from marl_gn.compat import FlatSoftUpdate
from marl_gn.config.algorithms import Algorithm
from marl_gn.control.expansion import ValueExpansion
from marl_gn.control.td3 import TD3DDPGLoss
from marl_gn.modules import CriticView, DynamicsModel, GNEmbedding
from marl_gn.modules import keys as mkeys
from marl_gn.modules.local_obs import LocalObservation, shared_local_observations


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
        spec (Algorithm | None): The algorithm's declaration (``None`` for a learner assembled
            by hand).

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
        spec: Algorithm | None = None,
        return_scale: nn.Module | None = None,
    ) -> None:
        super().__init__()
        self.spec = spec
        self.return_scale = return_scale  # control.return_norm's statistics, in state_dict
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
        self._replay_views: list[LocalObservation] | None = None  # replay_views(), found once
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

    def critic_views(self) -> dict[str, CriticView]:
        """The :class:`~marl_gn.modules.CriticView` of every group's critic (that builds its
        input), found among the critic's modules."""
        views = {}
        for g, loss in self.losses.items():
            found = [m for m in loss.value_network.modules() if isinstance(m, CriticView)]
            if len(found) != 1:
                raise ValueError(
                    f"the critic of group {g!r} holds {len(found)} critic views, not 1"
                )
            views[g] = found[0]
        return views

    @property
    def cross_group_targets(self) -> bool:
        """Whether a critic reads other groups' actions (MADDPG with several groups), so that
        every group's target action at ``t + 1`` is written before the losses
        (:meth:`write_next_target_actions`)."""
        return len(self.groups) > 1 and any(
            v.layout.reads_other_groups for v in self.critic_views().values()
        )

    def replay_exclude(self, *, keep_views: bool = False) -> list[tuple[str, ...]]:
        """Keys of a collected step that the replay buffer does not store: what the update
        recomputes (the policy's outputs other than the action and the next hidden graph; with
        ``keep_views`` the local views of :meth:`store_views` are kept) and what it never reads
        (episode returns, task metrics)."""
        out = [k for k in self.collector_policy.out_keys if k[0] != keys.NEXT]
        kept = set(self.view_keys()) if keep_views else set()
        derived = [k for k in out if k[-1] != keys.ACTION and tuple(k) not in kept]
        for g in self.groups:
            derived += [(g, keys.EPISODE_REWARD), (keys.NEXT, g, keys.EPISODE_REWARD)]
        return [*derived, (keys.METRICS,), (keys.NEXT, keys.METRICS)]

    def replay_views(self) -> list[LocalObservation]:
        """The local-view modules whose views the replay buffer can store with each transition,
        one per output key (:meth:`store_views`); none where two modules write one key with
        different sizes. Found once (the modules are fixed when the learner is built)."""
        if self._replay_views is None:
            found: dict = {}
            for module in self.modules():
                if isinstance(module, LocalObservation):
                    found.setdefault(module.out_keys[0], []).append(module)
            sizes = {k: {(m.landmarks, m.agents) for m in ms} for k, ms in found.items()}
            self._replay_views = [ms[0] for k, ms in found.items() if len(sizes[k]) == 1]
        return self._replay_views

    def view_keys(self) -> list[tuple[str, ...]]:
        """The keys of the stored views at ``t`` and ``t + 1`` (:meth:`store_views`)."""
        now = [tuple(m.out_keys[0]) for m in self.replay_views()]
        return [*now, *((keys.NEXT, *k) for k in now)]

    def store_views(self, batch: TensorDictBase) -> TensorDictBase:
        """``batch`` (collected transitions) with the local views at ``t`` and ``t + 1`` that
        the update reads, in a shallow copy: the update then takes them from the replayed
        transition instead of computing them for every sampled batch
        (:meth:`replayed_views`). The same numbers as computed there (the view of a row does
        not depend on the batch around it, tested)."""
        batch = batch.clone(recurse=False)
        for module in self.replay_views():
            module(batch)
            module(batch.get(keys.NEXT))
        return batch

    @contextmanager
    def replayed_views(self, batch: TensorDictBase) -> Iterator[None]:
        """Context of one update on the replayed ``batch``: the local views it holds
        (:meth:`store_views`) are the local view module's results for its node states at ``t``
        and ``t + 1``, registered before anything (value expansion's imagined steps) writes
        other states into it, so that only these very tensors take them."""
        if self._compiled is not None:  # compiled losses share nothing (shared_passes)
            yield
            return
        with shared_local_observations():
            for module in self.replay_views():
                module.share(batch)
                module.share(batch.get(keys.NEXT))
            yield

    def shared_passes(self) -> AbstractContextManager:
        """Context of one update in which equal calls of the parts that the losses read more
        than once share one pass: the GN embedding (:meth:`GNEmbedding.shared_passes`) and the
        local view (:func:`~marl_gn.modules.local_obs.shared_local_observations`, with the
        views of :meth:`replayed_views` where the update runs inside it); a no-op when
        compiled."""
        if self._compiled is not None:
            return nullcontext()
        stack = ExitStack()
        stack.enter_context(shared_local_observations())
        if self.embedding is not None:
            stack.enter_context(self.embedding.shared_passes())
        return stack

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

    def copy_target_actors(self) -> None:
        """Set every target actor to its online actor, at once (after a warm start that trained
        the actors, :func:`~marl_gn.control.imitation.imitate`)."""
        for loss in self.losses.values():
            loss.target_actor_network_params.data.update_(loss.actor_network_params.data)

    def step_exploration(self, steps: int = 1) -> None:
        """Anneal every exploration module by ``steps``."""
        for module in self.explorations.values():
            module.step(steps)

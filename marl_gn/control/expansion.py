r"""Model-based value expansion (MVE, Feinberg et al. 2018): critics' targets from imagined steps.

The paper's future work ("we never use [the GN predictor] for any explicit model based learning
procedure"): a next-state model of the agents (:class:`~marl_gn.modules.DynamicsModel`, the GN
module, an Interaction Network or an MLP on ``[node_state, action]``, ``control.model.kind``),
trained online on the replay buffer, rolls the target policies forward from every replayed
transition's real next state for :math:`H` (``control.model.horizon``) steps:

.. math::
    \hat s_{t+1} = s_{t+1}, \qquad \hat a_{t+k} = \mu'(\hat o_{t+k}), \qquad
    \hat s_{t+k+1} = f(\hat s_{t+k}, \hat a_{t+k}), \\
    y_t = r_t + \sum_{k=1}^{h} \gamma^k c\, \hat r_{t+k}
          + \gamma^{h+1} (1 - \hat d_{t+h+1})\, Q'(\hat s_{t+h+1}, \mu'(\hat o_{t+h+1}))

where the observations :math:`\hat o` and rewards :math:`\hat r` of the predicted node states are
the task's own code on them and the episode's landmarks (:class:`~marl_gn.envs.imagined.
ImaginedWorld`): only the dynamics are learnt. The expansion :math:`h = \min(H, L)` stops at the
episode's end as the model-free target does: :math:`L` is the number of steps the episode has left
after :math:`t + 1` (from TorchRL's ``StepCounter``), 0 when it ended there (a terminated
transition does not bootstrap, a truncated one bootstraps from its last state), and an imagined
termination (``terminate_on_success``) stops the rollout without a bootstrap. :math:`c` is
``control.reward_scale``. With ``gn_maddpg`` the GN embedding's hidden graph is carried along the
rollout as the collector carries it (the online module), and the target critic recomputes
:math:`E` at the bootstrap state from it.

The expanded target is written into a copy of the batch the way n-step returns are
(:mod:`marl_gn.control.returns`): the summed reward in ``("next", group, "reward")``, the
bootstrap state's entries in place of ``"next"``'s, its done flags, and :math:`h + 1` in
``(group, "steps_to_next_obs")``, from which TorchRL's TD(0) estimator takes :math:`\gamma^{h+1}`.
So every loss (DDPG, TD3's twin critics and target smoothing, the three critic views) computes
its target from it unchanged. ``kind: simulator`` uses the torch simulator's own step: the exact
model, which separates "value expansion helps" from "the learnt model is good enough". Every step
is batched over transitions, agents and groups; the loop is over the :math:`H` steps only.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor

from marl_gn import keys
from marl_gn.config import RecipeConfig, RecipeError
from marl_gn.envs.imagined import ImaginedWorld
from marl_gn.errors import MarlGnError
from marl_gn.modules import DynamicsModel
from marl_gn.modules import keys as mkeys

log = logging.getLogger("marl_gn")

STEP_COUNT = "step_count"  # TorchRL's StepCounter: steps since the episode's reset
ERROR_SAMPLES = 256  # replayed trajectories of the logged model errors


@dataclass
class ValueExpansion:
    """The imagined H-step targets of every group (module doc).

    Attributes:
        world (ImaginedWorld): The task's observations and rewards on node states.
        horizon (int): ``H``.
        gamma (float): The discount.
        max_steps (int): Episode length (``env.max_steps``).
        reward_scale (float): ``control.reward_scale``, applied to the imagined rewards as the
            buffer's rewards have it.
    """

    world: ImaginedWorld
    horizon: int
    gamma: float
    max_steps: int
    reward_scale: float = 1.0

    @torch.no_grad()
    def __call__(self, algo, batch: TensorDictBase) -> TensorDictBase:
        """A copy of ``batch`` ``[B]`` whose ``"next"`` entries, rewards, done flags and
        ``steps_to_next_obs`` give the expanded target (``batch`` is not changed)."""
        if self.horizon == 0:
            return batch
        groups, nxt = list(algo.groups), batch.get(keys.NEXT)
        slices = self.world.groups  # every group's agents, simulator order
        state = torch.cat([nxt.get((g, keys.NODE_STATE)) for g in groups], dim=-2)
        landmarks = nxt.get(keys.LANDMARK_POS)
        steps_done = nxt.get(STEP_COUNT).reshape(-1)
        ended = nxt.get(keys.TERMINATED).reshape(-1) | nxt.get(keys.TRUNCATED).reshape(-1)
        h = (self.max_steps - steps_done).clamp(0, self.horizon).masked_fill(ended, 0)
        cur = _entries(nxt, groups, algo.embedding is not None)
        final = cur.clone()
        total = {g: torch.zeros_like(nxt.get((g, keys.REWARD))) for g in groups}
        steps = torch.ones_like(h)
        term = nxt.get(keys.TERMINATED).reshape(-1).clone()
        alive = torch.ones_like(term)
        for k in range(1, self.horizon + 1):
            use = (h >= k) & alive
            if not bool(use.any()):
                break
            actions = _target_actions(algo, cur)
            if algo.dynamics is None:  # kind: simulator
                state = self.world.step(state, landmarks, actions)
            else:
                joint = torch.cat([actions[g] for g in groups], dim=-2)
                state = algo.dynamics(state, joint)
            obs, rewards, term_k = self.world.outputs(state, landmarks)
            cur = _next_entries(cur, obs, state, slices, landmarks)
            weight = (self.gamma**k * self.reward_scale) * use.to(state.dtype)
            for g in groups:
                total[g] += weight.view(-1, 1, 1) * rewards[g]
            final = _where(use, cur, final)
            steps = torch.where(use, k + 1, steps)
            term = torch.where(use, term_k, term)
            alive = alive & ~(use & term_k)
        trunc = ~term & (steps_done + steps - 1 >= self.max_steps)
        return _expanded(batch, groups, final, total, steps, term, trunc)


def _where(mask: Tensor, a: TensorDictBase, b: TensorDictBase) -> TensorDictBase:
    """``a`` where ``mask`` ``[B]`` is true, else ``b``, leaf by leaf."""
    return a.apply(lambda x, y: torch.where(mask.view(-1, *[1] * (x.dim() - 1)), x, y), b)


def _entries(nxt: TensorDictBase, groups: list[str], hidden: bool) -> TensorDictBase:
    """What the target actors and the GN embedding read of a state: observations, node states,
    the hidden graph the GN module reads there, the landmarks."""
    leaves = [keys.OBSERVATION, keys.NODE_STATE] + ([mkeys.GN_HIDDEN] if hidden else [])
    selected = [(g, leaf) for g in groups for leaf in leaves]
    return nxt.select(*selected, keys.LANDMARK_POS).clone(False)


def _target_actions(algo, cur: TensorDictBase) -> dict[str, Tensor]:
    """Every group's target action at ``cur`` (deterministic: the target policy, without TD3's
    smoothing, which the loss adds at the bootstrap state as it always does); with a GN
    embedding, the hidden graph of the next step written into ``cur`` by the online module."""
    td = cur.clone(False)
    for loss in algo.losses.values():
        with loss.target_actor_network_params.to_module(loss.actor_network):
            loss.actor_network(td)
    if algo.embedding is not None:
        algo.embedding(td)  # reads the target actions where E reads actions
        for g in algo.groups:
            cur.set((keys.NEXT, g, mkeys.GN_HIDDEN), td.get((keys.NEXT, g, mkeys.GN_HIDDEN)))
    return {g: td.get((g, keys.ACTION)) for g in algo.groups}


def _next_entries(
    cur: TensorDictBase, obs: dict, state: Tensor, slices: dict[str, slice], landmarks: Tensor
) -> TensorDictBase:
    out = TensorDict({keys.LANDMARK_POS: landmarks}, batch_size=cur.batch_size)
    for g, sl in slices.items():
        out.set((g, keys.OBSERVATION), obs[g])
        out.set((g, keys.NODE_STATE), state[:, sl])
        if (keys.NEXT, g, mkeys.GN_HIDDEN) in cur.keys(True):
            out.set((g, mkeys.GN_HIDDEN), cur.get((keys.NEXT, g, mkeys.GN_HIDDEN)))
    return out


def _expanded(batch, groups, final, total, steps, term, trunc) -> TensorDictBase:
    out = batch.clone(False)
    done = term | trunc
    for g in groups:
        n = total[g].shape[-2]
        per_agent = {
            k: v.view(-1, 1, 1).expand(-1, n, 1)
            for k, v in ((keys.TERMINATED, term), (keys.TRUNCATED, trunc), (keys.DONE, done))
        }
        for leaf in final.get(g).keys():  # noqa: SIM118 (a TensorDict's keys)
            out.set((keys.NEXT, g, leaf), final.get((g, leaf)))
        out.set((keys.NEXT, g, keys.REWARD), batch.get((keys.NEXT, g, keys.REWARD)) + total[g])
        for k, v in per_agent.items():
            out.set((keys.NEXT, g, k), v.clone())
        out.set(keys.group_key(g, mkeys.STEPS_TO_NEXT_OBS), steps.view(-1, 1, 1).expand(-1, n, 1))
    for k, v in ((keys.TERMINATED, term), (keys.TRUNCATED, trunc), (keys.DONE, done)):
        out.set((keys.NEXT, k), v.view(-1, 1).clone())
    return out


def build_dynamics(recipe: RecipeConfig, groups: dict[str, int], action_dim: int):
    """The recipe's dynamics model and value expansion (``control.model``).

    Returns:
        (DynamicsModel | None, ValueExpansion | None): ``(None, None)`` for ``kind: none``; the
        model is ``None`` for ``kind: simulator``.

    Raises:
        RecipeError: A checkpoint that is not a state predictor of ``kind``, or of other sizes.
    """
    m, e = recipe.control.model, recipe.env
    if m.kind == "none":
        return None, None
    num_agents = sum(groups.values())
    model = None
    if m.kind != "simulator" and m.checkpoint:
        try:
            model, info = DynamicsModel.from_checkpoint(m.checkpoint)
        except MarlGnError as err:
            raise RecipeError(str(err), source="control.model.checkpoint") from None
        kwargs = info["model_kwargs"]
        if info["model_name"] != m.kind or kwargs.get("in_features") != 4 + action_dim:
            raise RecipeError(
                f"holds the {info['model_name']!r} model, reading {kwargs.get('in_features')} "
                f"numbers per agent; control.model.kind {m.kind!r} on this task reads "
                f"{4 + action_dim} (node state and action)",
                source="control.model.checkpoint",
            )
        if kwargs.get("num_nodes", num_agents) != num_agents:
            raise RecipeError(
                f"holds an MLP of {kwargs['num_nodes']} agents; this run has {num_agents}",
                source="control.model.checkpoint",
            )
    elif m.kind != "simulator":
        model = DynamicsModel.new(
            m.kind,
            num_agents=num_agents,
            action_dim=action_dim,
            hidden_size=m.hidden_size,
            num_layers=m.num_layers,
        )
    if model is not None:
        model.requires_grad_(m.train)
    world = ImaginedWorld(e.task, e.num_agents, task_kwargs=e.task_kwargs, device=recipe.device)
    expansion = ValueExpansion(
        world,
        horizon=m.horizon,
        gamma=recipe.control.gamma,
        max_steps=e.max_steps,
        reward_scale=recipe.control.reward_scale,
    )
    return model, expansion


def model_batch(algo, batch: TensorDictBase) -> tuple[Tensor, Tensor, Tensor]:
    """``(s_t, a_t, s_{t+1})`` of every agent ``[B, A, .]`` of a replayed batch."""
    groups = list(algo.groups)
    state = torch.cat([batch.get((g, keys.NODE_STATE)) for g in groups], dim=-2)
    action = torch.cat([batch.get((g, keys.ACTION)) for g in groups], dim=-2)
    nxt = torch.cat([batch.get((keys.NEXT, g, keys.NODE_STATE)) for g in groups], dim=-2)
    return state, action, nxt


@torch.no_grad()
def model_errors(algo, buffer, horizon: int, samples: int = ERROR_SAMPLES) -> dict[str, float]:
    """The model's position error after 1 and ``horizon`` recursive steps on replayed
    trajectories: ``train/model/position_error_1`` and ``_H``, the mean distance between the
    predicted and the real positions with the replayed actions, from up to ``samples`` random
    starts whose next ``horizon`` transitions are stored one after the other within one episode
    (drawn from a generator of their own: the training's random streams do not move)."""
    h, n = max(1, horizon), len(buffer)
    if algo.dynamics is None or n < h:
        return {}
    gen = torch.Generator().manual_seed(n)
    idx = torch.randint(0, n - h + 1, (samples, 1), generator=gen) + torch.arange(h)  # [S, h]
    rows = buffer.storage[idx.reshape(-1)].reshape(samples, h)
    state, action, nxt = model_batch(algo, rows)  # [S, h, A, .]
    linked = (nxt[:, :-1] == state[:, 1:]).flatten(2).all(-1)  # [S, h - 1]
    ended = rows.get((keys.NEXT, keys.DONE)).reshape(samples, h)[:, :-1]
    ok = (linked & ~ended).all(-1)
    if not bool(ok.any()):
        return {}
    s, out = state[ok, 0], {}
    for k in range(h):
        s = algo.dynamics(s, action[ok, k])
        if k + 1 in (1, h):
            err = (s[..., keys.POS_SLICE] - nxt[ok, k][..., keys.POS_SLICE]).norm(dim=-1)
            out[f"train/model/position_error_{k + 1}"] = err.mean().item()
    return out

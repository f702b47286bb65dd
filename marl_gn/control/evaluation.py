"""Evaluation: the deterministic policy on fixed seeds, K episodes side by side.

Reports the mean per-agent episode return (averaged over agents, groups and episodes, the units of
:func:`marl_gn.envs.mean_episode_return`), the return of each group, the task metrics of
:func:`marl_gn.envs.episode_metrics` and, for simple_spread, the normalized score
``(R - R_random) / (R_greedy - R_random)`` against the random and greedy policies on the same
episodes, with the normalized scores of the decentralized scripted policies
(:data:`~marl_gn.envs.SCRIPTED_REFERENCES`) beside it as ``eval/reference/<name>``. Given the
critics (``evaluate(policy, critics=...)``, :func:`~marl_gn.control.diagnostics.critic_values`),
it also compares their Q on the episodes with the discounted return that followed
(:func:`~marl_gn.control.diagnostics.overestimation`).

Example:
    >>> from marl_gn.config import load_recipe
    >>> from marl_gn.envs import RandomPolicy
    >>> _ = torch.manual_seed(0)  # RandomPolicy draws from torch's global generator
    >>> cfg = load_recipe({}, ["control.eval.episodes=4"])
    >>> ev = Evaluator(cfg)
    >>> out = ev.evaluate(RandomPolicy(ev.env.action_spec))
    >>> -0.3 < out["eval/normalized_score"] < 0.3
    True
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from marl_gn import keys
from marl_gn.config import RecipeConfig
from marl_gn.control.builders import build_env
from marl_gn.control.diagnostics import Critic, overestimation
from marl_gn.envs import (
    SCRIPTED_REFERENCES,
    GreedySpreadPolicy,
    RandomPolicy,
    episode_metrics,
    normalized_score,
)
from marl_gn.runs.seeding import preserved_random_state


class Evaluator:
    """Runs K evaluation episodes of a policy, always from the same starts.

    Args:
        cfg (RecipeConfig): The recipe (``env`` and ``control.eval``).
        hidden_size (int | None): ``H`` of the policy's GN embedding, whose hidden graph the
            environment then carries (``MultiAgentDDPG.embedding.hidden_size``); ``None`` without.
        num_agents (int | None): Evaluate at another number of agents than ``env.num_agents``.
        episodes (int | None): Overrides ``control.eval.episodes``.

    Attributes:
        env (TransformedEnv): The evaluation environment (``K`` environments).
        reference (dict[str, float]): The returns of ``random``, ``greedy`` and the scripted
            policies of :data:`~marl_gn.envs.SCRIPTED_REFERENCES` (simple_spread only).
    """

    def __init__(
        self,
        cfg: RecipeConfig,
        *,
        hidden_size: int | None = None,
        num_agents: int | None = None,
        episodes: int | None = None,
    ) -> None:
        c = cfg.control
        self.seed = c.eval.seed
        self.gamma = c.gamma
        self.max_steps = cfg.env.max_steps
        self.env = build_env(
            cfg,
            num_envs=episodes or c.eval.episodes,
            num_agents=num_agents,
            seed=self.seed,
            hidden_size=hidden_size,
        )
        self.reference: dict[str, float] = {}
        if cfg.env.task == "simple_spread":
            base = self.env.base_env
            with preserved_random_state():  # the same random actions in every run
                torch.manual_seed(self.seed)
                random_return = self._return(self._rollout(RandomPolicy(base.action_spec)))
            self.reference = {
                "random": random_return,
                "greedy": self._return(self._rollout(GreedySpreadPolicy.for_env(base))),
            }
            for name, scripted in SCRIPTED_REFERENCES.items():
                self.reference[name] = self._return(self._rollout(scripted.for_env(base)))

    def _rollout(self, policy):
        """The K episodes from the evaluation seeds, leaving training's random streams as they
        were (VMAS reseeds the global generators at a seeded reset)."""
        with preserved_random_state():
            self.env.set_seed(self.seed)
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                return self.env.rollout(self.max_steps, policy, break_when_any_done=False)

    def _group_returns(self, td) -> dict[str, float]:
        last = td[..., -1].get(keys.NEXT)
        return {
            g: float(last.get((g, keys.EPISODE_REWARD)).mean()) for g in self.env.base_env.groups
        }

    def _return(self, td) -> float:
        return sum(self._group_returns(td).values()) / len(self.env.base_env.groups)

    def evaluate(self, policy, critics: Mapping[str, Critic] | None = None) -> dict[str, float]:
        """Evaluate ``policy`` (deterministic) on the fixed episodes.

        Args:
            policy (Callable): TensorDict policy writing every group's action.
            critics (Mapping[str, Critic] | None): Per group, a function from steps to the Q of
                every agent (:func:`~marl_gn.control.diagnostics.critic_values`): their Q on the
                episodes' states and the policy's actions against the discounted return.

        Returns:
            dict[str, float]: ``eval/return``, ``eval/return/<group>``, ``eval/<metric>``,
            ``eval/normalized_score`` and ``eval/reference/<name>`` (simple_spread), and with
            ``critics`` ``eval/<group>/q``, ``eval/<group>/mc_return`` and
            ``eval/<group>/q_minus_return``.
        """
        td = self._rollout(policy)
        groups = self._group_returns(td)
        out = {"eval/return": sum(groups.values()) / len(groups)}
        if len(groups) > 1:
            out.update({f"eval/return/{g}": v for g, v in groups.items()})
        out.update({f"eval/{k}": float(v.mean()) for k, v in episode_metrics(td).items()})
        if self.reference:
            out["eval/normalized_score"] = float(
                normalized_score(
                    out["eval/return"], self.reference["random"], self.reference["greedy"]
                )
            )
            for name in SCRIPTED_REFERENCES:
                score = normalized_score(
                    self.reference[name], self.reference["random"], self.reference["greedy"]
                )
                out[f"eval/reference/{name}"] = float(score)
        if critics:
            out.update(overestimation(td, critics, self.gamma))
        return out

"""Evaluation: the deterministic policy on fixed seeds, K episodes in chunks side by side.

Reports the mean per-agent episode return (averaged over agents, groups and episodes, the units of
:func:`marl_gn.envs.mean_episode_return`), the return of each group, the task metrics of
:func:`marl_gn.envs.episode_metrics` and, for simple_spread, the normalized score
``(R - R_random) / (R_greedy - R_random)`` against the random and greedy policies on the same
episodes, with the normalized scores of the decentralized scripted policies
(:data:`~marl_gn.envs.SCRIPTED_REFERENCES`) beside it as ``eval/reference/<name>``. Given the
critics (``evaluate(policy, critics=...)``, :func:`~marl_gn.control.diagnostics.critic_values`),
it also compares their Q on the episodes with the discounted return that followed (the
quantities of :func:`~marl_gn.control.diagnostics.overestimation`).

Episode ``k`` always starts from seed ``control.eval.seed + k``. The K episodes run in chunks of
at most ``chunk_size`` (:data:`~marl_gn.control.memory.EVAL_CHUNK`, 1000) environments, chunk
``j`` seeded with ``control.eval.seed + j * chunk_size``, so that an evaluation's memory does not
grow with K. Up to one chunk (every shipped schedule) the evaluation is what it always was: one
batch of K episodes, float32 means over them, the random reference drawing from torch's global
generator seeded with ``control.eval.seed``. With several chunks every mean is the chunks' means
weighted by their sizes (equal to the one-batch mean up to float rounding), and the random
reference of the chunk starting at episode ``k`` is seeded with ``control.eval.seed + k``. (VMAS
draws the starts of a whole batch from one seed: there the episodes depend on the chunk size.)

Example:
    >>> from marl_gn.config import load_recipe
    >>> from marl_gn.envs import RandomPolicy
    >>> _ = torch.manual_seed(0)  # RandomPolicy draws from torch's global generator
    >>> cfg = load_recipe({}, ["control.eval.episodes=4"])
    >>> ev = Evaluator(cfg)
    >>> out = ev.evaluate(RandomPolicy(ev.env.action_spec))
    >>> -0.3 < out["eval/normalized_score"] < 0.3
    True
    >>> greedy = GreedySpreadPolicy.for_env(ev.env.base_env)
    >>> chunked = Evaluator(cfg, chunk_size=3).evaluate(greedy)  # chunks of 3 and 1
    >>> abs(chunked["eval/return"] - ev.evaluate(greedy)["eval/return"]) < 1e-5
    True
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Iterator, Mapping

import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from marl_gn import keys
from marl_gn.config import RecipeConfig
from marl_gn.control.builders import build_env
from marl_gn.control.diagnostics import Critic, overestimation
from marl_gn.control.memory import EVAL_CHUNK, check_evaluation_memory
from marl_gn.envs import (
    SCRIPTED_REFERENCES,
    GreedySpreadPolicy,
    RandomPolicy,
    episode_metrics,
    normalized_score,
)
from marl_gn.envs.tasks import TRAINING_ONLY_KWARGS
from marl_gn.runs.seeding import preserved_random_state

Policy = Callable[[TensorDictBase], TensorDictBase]
"""A TensorDict policy: writes every group's action."""
CRITIC_STATISTICS = ("q", "mc_return", "q_minus_return")
"""What :meth:`Evaluator.evaluate` reports of each group's critic: ``eval/<group>/<name>``."""


class Evaluator:
    """Runs K evaluation episodes of a policy, always from the same starts, in chunks.

    Args:
        cfg (RecipeConfig): The recipe (``env`` and ``control.eval``).
        hidden_size (int | None): ``H`` of the policy's GN embedding, whose hidden graph the
            environment then carries (``MultiAgentDDPG.embedding.hidden_size``); ``None`` without.
        num_agents (int | None): Evaluate at another number of agents than ``env.num_agents``.
        episodes (int | None): Overrides ``control.eval.episodes``.
        chunk_size (int | None): The most episodes run side by side (default
            :data:`~marl_gn.control.memory.EVAL_CHUNK`); K episodes run as
            ``ceil(K / chunk_size)`` chunks, on one environment of ``chunk_size`` (and one for
            the last, shorter chunk).
        progress (bool, default False): Show a progress bar over the episodes of an evaluation of
            more than one chunk (the references' at construction, the policy's at each call).

    Attributes:
        env (TransformedEnv): The environment of one chunk (``min(K, chunk_size)``
            environments).
        episodes (int): K.
        reference (dict[str, float]): The returns of ``random``, ``greedy`` and the scripted
            policies of :data:`~marl_gn.envs.SCRIPTED_REFERENCES` (simple_spread only).

    Raises:
        ResourceError: One chunk cannot fit in the memory available
            (:func:`~marl_gn.control.memory.check_evaluation_memory`, before anything is built).
    """

    def __init__(
        self,
        cfg: RecipeConfig,
        *,
        hidden_size: int | None = None,
        num_agents: int | None = None,
        episodes: int | None = None,
        chunk_size: int | None = None,
        progress: bool = False,
    ) -> None:
        cfg = scored_recipe(cfg)
        chunk_size = EVAL_CHUNK if chunk_size is None else chunk_size
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be at least 1, got {chunk_size}")
        c = cfg.control
        self.seed = c.eval.seed
        self.gamma = c.gamma
        self.max_steps = cfg.env.max_steps
        self.episodes = episodes or c.eval.episodes
        self.chunk_size = min(chunk_size, self.episodes)
        self.progress = progress
        check_evaluation_memory(cfg, num_agents=num_agents, episodes=self.chunk_size)
        self._cfg, self._num_agents, self._hidden_size = cfg, num_agents, hidden_size
        self._envs: dict[int, TransformedEnv] = {}
        self.env = self._env(self.chunk_size)
        self.groups = list(self.env.base_env.groups)
        self.reference: dict[str, float] = {}
        if cfg.env.task == "simple_spread":
            base = self.env.base_env

            def random(start: int, env: TransformedEnv) -> Policy:
                return RandomPolicy(env.base_env.action_spec)

            random_means = self._means(random, "reference random", seeded=True)
            self.reference["random"] = self._return(random_means)
            references = {"greedy": _every_chunk(GreedySpreadPolicy, base)}
            for name, scripted in SCRIPTED_REFERENCES.items():
                references[name] = _every_chunk(scripted, base)
            for name, policy in references.items():
                self.reference[name] = self._return(self._means(policy, f"reference {name}"))

    def _env(self, size: int) -> TransformedEnv:
        """The environment of a chunk of ``size`` episodes (built once)."""
        if size not in self._envs:
            self._envs[size] = build_env(
                self._cfg,
                num_envs=size,
                num_agents=self._num_agents,
                seed=self.seed,
                hidden_size=self._hidden_size,
            )
        return self._envs[size]

    def _chunks(self) -> Iterator[tuple[int, TransformedEnv]]:
        """``(first episode, environment)`` of every chunk, in order."""
        for start in range(0, self.episodes, self.chunk_size):
            yield start, self._env(min(self.chunk_size, self.episodes - start))

    def _rollout(
        self, policy: Policy, start: int = 0, env: TransformedEnv | None = None
    ) -> TensorDictBase:
        """Episodes ``start, start + 1, ...`` on ``env`` (default the first chunk's), from their
        evaluation seeds, leaving training's random streams as they were (VMAS reseeds the
        global generators at a seeded reset)."""
        env = self.env if env is None else env
        with preserved_random_state():
            env.set_seed(self.seed + start)
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                return env.rollout(self.max_steps, policy, break_when_any_done=False)

    def _means(
        self,
        policy: Callable[[int, TransformedEnv], Policy],
        desc: str,
        critics: Mapping[str, Critic] | None = None,
        *,
        seeded: bool = False,
    ) -> dict[str, float]:
        """The mean of every statistic of :meth:`_chunk_means` over the K episodes;
        ``policy(first episode, environment)`` gives each chunk's policy. With one chunk these
        are that chunk's means as they always were (float32 means of the K episodes); with
        several, the chunks' means weighted by their sizes. ``seeded``: the policy draws from
        torch's global generator, seeded with ``eval.seed + first episode`` per chunk (the
        random reference)."""
        from tqdm import tqdm

        parts: list[tuple[int, dict[str, float]]] = []
        shown = self.progress and self.episodes > self.chunk_size
        with tqdm(
            total=self.episodes,
            desc=desc,
            unit="episode",
            disable=not shown,
            file=sys.stderr,
            dynamic_ncols=True,
            leave=False,
        ) as bar:
            for start, env in self._chunks():
                with preserved_random_state():  # the same random actions in every run
                    if seeded:
                        torch.manual_seed(self.seed + start)
                    td = self._rollout(policy(start, env), start, env)
                size = env.batch_size[0]
                parts.append((size, self._chunk_means(td, critics)))
                bar.update(size)
        if len(parts) == 1:
            return parts[0][1]
        return {
            name: sum(size * means[name] for size, means in parts) / self.episodes
            for name in parts[0][1]
        }

    def _chunk_means(
        self, td: TensorDictBase, critics: Mapping[str, Critic] | None
    ) -> dict[str, float]:
        """The means over one chunk's episodes: the final episode return of each group (over
        its agents), the metrics and, with ``critics``, their Q against the discounted return
        (:func:`~marl_gn.control.diagnostics.overestimation`)."""
        last = td[..., -1].get(keys.NEXT)
        out = {
            f"eval/return/{g}": float(last.get((g, keys.EPISODE_REWARD)).mean())
            for g in self.groups
        }
        out.update({f"eval/{k}": float(v.mean()) for k, v in episode_metrics(td).items()})
        if critics:
            out.update(overestimation(td, critics, self.gamma))
        return out

    def _return(self, means: Mapping[str, float]) -> float:
        return sum(means[f"eval/return/{g}"] for g in self.groups) / len(self.groups)

    def evaluate(self, policy, critics: Mapping[str, Critic] | None = None) -> dict[str, float]:
        """Evaluate ``policy`` (deterministic) on the fixed episodes.

        Args:
            policy (Callable): TensorDict policy writing every group's action (for any batch
                size: the chunks may differ in size).
            critics (Mapping[str, Critic] | None): Per group, a function from steps to the Q of
                every agent (:func:`~marl_gn.control.diagnostics.critic_values`): their Q on the
                episodes' states and the policy's actions against the discounted return.

        Returns:
            dict[str, float]: ``eval/return``, ``eval/return/<group>``, ``eval/<metric>``,
            ``eval/normalized_score`` and ``eval/reference/<name>`` (simple_spread), and with
            ``critics`` ``eval/<group>/q``, ``eval/<group>/mc_return`` and
            ``eval/<group>/q_minus_return`` (means over episodes, steps and agents; the
            episodes are truncated, so ``G`` of a late step lacks the tail that the critic,
            bootstrapping through truncation, counts).
        """
        means = self._means(lambda start, env: policy, "evaluate", critics)
        groups = {g: means.pop(f"eval/return/{g}") for g in self.groups}
        critic = {f"eval/{g}/{name}" for g in critics or {} for name in CRITIC_STATISTICS}
        out = {"eval/return": sum(groups.values()) / len(groups)}
        if len(groups) > 1:
            out.update({f"eval/return/{g}": v for g, v in groups.items()})
        out.update({k: v for k, v in means.items() if k not in critic})
        if self.reference:
            random, greedy = self.reference["random"], self.reference["greedy"]
            out["eval/normalized_score"] = float(
                normalized_score(out["eval/return"], random, greedy)
            )
            for name in SCRIPTED_REFERENCES:
                score = normalized_score(self.reference[name], random, greedy)
                out[f"eval/reference/{name}"] = float(score)
        out.update({k: v for k, v in means.items() if k in critic})
        return out


def scored_recipe(cfg: RecipeConfig) -> RecipeConfig:
    """``cfg`` with every task argument that shapes the training reward
    (:data:`~marl_gn.envs.tasks.TRAINING_ONLY_KWARGS`, e.g. simple_spread's
    ``credit="difference"``) set back to the task's own reward: what evaluations score.

    Args:
        cfg (RecipeConfig): A recipe.

    Returns:
        RecipeConfig: ``cfg`` itself when it sets none of them, else a copy.

    Example:
        >>> from marl_gn.config import RecipeConfig
        >>> cfg = RecipeConfig()
        >>> cfg.env.task_kwargs = {"credit": "difference", "local_ratio": 0.5}
        >>> scored_recipe(cfg).env.task_kwargs
        {'credit': 'shared', 'local_ratio': 0.5}
    """
    kw = cfg.env.task_kwargs
    if not kw.keys() & TRAINING_ONLY_KWARGS.keys():
        return cfg
    task_kwargs = {k: TRAINING_ONLY_KWARGS.get(k, v) for k, v in kw.items()}
    return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, task_kwargs=task_kwargs))


def _every_chunk(policy: type, env) -> Callable[[int, TransformedEnv], Policy]:
    """A scripted policy of ``env``'s action form, the same for every chunk."""
    built = policy.for_env(env)
    return lambda start, chunk: built

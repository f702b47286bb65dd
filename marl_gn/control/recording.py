"""Recording evaluation episodes as frames, for videos of what a policy does.

:class:`EpisodeRecorder` runs the deterministic policy for K episodes, one after the other, on a
single environment started from the evaluation seeds, and renders every step headless with the
environment's ``render`` (mpe2's pygame renderer, or the NumPy renderer of the torch and VMAS
backends). With the PettingZoo and torch backends, recorded episode ``k`` is evaluation episode
``k`` of :class:`~marl_gn.control.Evaluator` (both start sub-environment ``k`` from
``control.eval.seed + k``); VMAS seeds a whole batch at once, so its recorded episodes have other
starts.

Example:
    >>> from marl_gn.config import load_recipe
    >>> from marl_gn.envs import RandomPolicy
    >>> cfg = load_recipe({}, ["env.num_agents=2", "env.max_steps=3"])
    >>> rec = EpisodeRecorder(cfg)
    >>> frames = rec.record(RandomPolicy(rec.env.action_spec))
    >>> frames.shape, frames.dtype  # the start and 3 steps, 700 x 700 RGB
    ((4, 700, 700, 3), dtype('uint8'))
"""

from __future__ import annotations

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from marl_gn.config import RecipeConfig
from marl_gn.control.builders import build_env
from marl_gn.runs.seeding import preserved_random_state


class EpisodeRecorder:
    """Renders K episodes of a deterministic policy on one environment.

    Args:
        cfg (RecipeConfig): The recipe (``env`` and ``control.eval.seed``).
        hidden_size (int | None): ``H`` of the policy's GN embedding, whose hidden graph the
            environment then carries; ``None`` without.
        num_agents (int | None): Record at another number of agents than ``env.num_agents``.
        episodes (int, default 1): Episodes K per recording.

    Attributes:
        env (TransformedEnv): The environment (one, not batched over episodes).
    """

    def __init__(
        self,
        cfg: RecipeConfig,
        *,
        hidden_size: int | None = None,
        num_agents: int | None = None,
        episodes: int = 1,
    ) -> None:
        if episodes < 1:
            raise ValueError(f"episodes must be at least 1, got {episodes}")
        self.seed = cfg.control.eval.seed
        self.max_steps = cfg.env.max_steps
        self.episodes = episodes
        self.env = build_env(
            cfg, num_envs=1, num_agents=num_agents, seed=self.seed, hidden_size=hidden_size
        )

    def _frame(self) -> np.ndarray:
        return self.env.base_env.render(0)

    def record(self, policy) -> np.ndarray:
        """Run the K episodes of ``policy`` (deterministic) and return every frame.

        Each episode gives ``env.max_steps + 1`` frames: the start, then one after every step.

        Args:
            policy (Callable): TensorDict policy writing every group's action.

        Returns:
            np.ndarray: ``uint8`` RGB frames of the episodes, one after the other.

        Shapes:
            - output: ``[K * (max_steps + 1), H, W, 3]``
        """
        frames: list[np.ndarray] = []
        with (
            preserved_random_state(),  # training's random streams stay as they were
            torch.no_grad(),
            set_exploration_type(ExplorationType.DETERMINISTIC),
        ):
            for k in range(self.episodes):
                self.env.set_seed(self.seed + k)
                td = self.env.reset()
                frames.append(self._frame())
                for _ in range(self.max_steps):  # not env.rollout: it resets at the last step
                    td = self.env.step(policy(td))
                    frames.append(self._frame())
                    td = step_mdp(
                        td,
                        keep_other=True,
                        exclude_action=False,
                        exclude_reward=True,
                        reward_keys=self.env.reward_keys,
                        action_keys=self.env.action_keys,
                        done_keys=self.env.done_keys,
                    )  # as env.rollout does
        return np.stack(frames)

"""VMAS backend: the same MPE tasks, vectorized over ``num_envs`` in PyTorch (CPU or GPU).

VMAS is an optional dependency (``pip install 'marl-gn[vmas]'``). Its tasks are ports of MPE, not
copies: observations, action form, rewards and collisions differ (see ``docs/envs.md``). The
TensorDict layout is the same as the PettingZoo backend's.

VMAS keeps one random state for all its environments (``vmas.Environment.vmas_random_state``, a
class attribute); each :class:`VmasMPEEnv` swaps in a state of its own around every call into
the simulator, so that the episodes of one environment (training's) do not depend on what another
(the evaluator's, reseeded at every evaluation) drew.

Example:
    >>> from marl_gn.envs.vmas_env import VmasMPEEnv
    >>> env = VmasMPEEnv("simple_spread", num_agents=3, num_envs=8, seed=0)
    >>> td = env.rollout(3)
    >>> td["agents", "observation"].shape, td["agents", "action"].shape
    (torch.Size([8, 3, 3, 14]), torch.Size([8, 3, 3, 2]))
"""

from __future__ import annotations

import contextlib
import importlib
import warnings
from collections.abc import Iterator

import numpy as np
import torch
from torch import Tensor

from marl_gn.envs.base import MPEEnvBase
from marl_gn.envs.render import draw_circles
from marl_gn.envs.tasks import check_task_kwargs, get_task, group_indices


def _shared_random_state(vmas) -> list:
    """The list that every VMAS environment seeds and draws from (torch, NumPy, Python states)."""
    return vmas.simulator.environment.Environment.vmas_random_state


_RESERVED = ("num_envs", "device", "continuous_actions", "max_steps", "seed", "dict_spaces")


def import_vmas():
    """Import VMAS or explain how to get it.

    Returns:
        module: ``vmas``.

    Raises:
        ImportError: VMAS is not installed; the message names the package and the extra.
    """
    try:
        return importlib.import_module("vmas")
    except ImportError as err:
        raise ImportError(
            "backend='vmas' needs the optional package 'vmas' (pip install 'marl-gn[vmas]' "
            "or pip install vmas)"
        ) from err


def _color(entity) -> np.ndarray:
    c = entity.color
    c = c.value if hasattr(c, "value") else c
    return torch.as_tensor(c, dtype=torch.float32).cpu().numpy()[:3]


class VmasMPEEnv(MPEEnvBase):
    """VMAS MPE scenario as a batched TorchRL environment.

    Args:
        task (str): Task name (``marl_gn.envs.tasks.TASKS``).
        num_agents (int | None, default None): Task size; ``None`` for the task default.
        num_envs (int, default 1): Number of vectorized environments.
        max_steps (int, default 25): Episode length.
        seed (int | None, default None): Seed of VMAS's random state, applied at the first reset
            (``vmas.Environment.reset(seed=...)``).
        device (str | torch.device, default "cpu"): Simulation and output device.
        **task_kwargs: Passed to the VMAS scenario.

    Attributes:
        sim: The ``vmas`` environment.

    Shapes:
        See :class:`~marl_gn.envs.base.MPEEnvBase`; the batch is ``[num_envs]``.
    """

    backend = "vmas"

    def __init__(
        self,
        task: str,
        *,
        num_agents: int | None = None,
        num_envs: int = 1,
        max_steps: int = 25,
        seed: int | None = None,
        device: str | torch.device = "cpu",
        **task_kwargs,
    ) -> None:
        spec = get_task(task)
        vmas = import_vmas()
        check_task_kwargs(task_kwargs, _RESERVED, owner=f"VMAS {spec.vmas_scenario}")
        kwargs = {**spec.size_kwargs(num_agents, "vmas"), **task_kwargs}
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                self.sim = vmas.make_env(
                    scenario=spec.vmas_scenario,
                    num_envs=num_envs,
                    device=device,
                    continuous_actions=True,
                    max_steps=max_steps,
                    seed=seed,
                    clamp_actions=True,
                    terminated_truncated=True,
                    **kwargs,
                )
            except (TypeError, ValueError, AssertionError) as err:
                raise ValueError(
                    f"task_kwargs: VMAS {spec.vmas_scenario} rejected {kwargs}"
                ) from err
        unused = [str(w.message) for w in caught if "not used by the scenario" in str(w.message)]
        if unused:
            raise ValueError(f"task_kwargs: {unused[0]}")
        sim = self.sim
        self._random_state = list(_shared_random_state(vmas))  # this environment's own stream
        groups = group_indices(spec, [a.name for a in sim.agents])
        bounds, obs_dims = {}, {}
        for g, idx in groups.items():
            box = sim.get_agent_action_space(sim.agents[idx[0]])
            bounds[g] = (box.low, box.high)
            obs_dims[g] = sim.observation_space[idx[0]].shape[-1]
        super().__init__(
            spec,
            groups=groups,
            obs_dims=obs_dims,
            action_bounds=bounds,
            num_landmarks=len(sim.world.landmarks),
            agent_size=[a.shape.radius for a in sim.agents],
            adversary=[bool(getattr(a, "adversary", False)) for a in sim.agents],
            num_envs=num_envs,
            max_steps=max_steps,
            device=device,
        )
        self._last_obs: list[Tensor] = []
        self._seed = seed

    def _set_seed(self, seed: int | None) -> None:
        # Applied at the next full reset, as vmas.Environment.reset(seed=...) does.
        self._seed = seed

    def _goal_index(self) -> Tensor:
        first = self.sim.agents[0]
        goal = getattr(first, "goal_b", None) or getattr(first, "goal", None)
        index = next((i for i, lm in enumerate(self.sim.world.landmarks) if lm is goal), -1)
        return torch.full((self.num_envs,), index, dtype=torch.long, device=self.sim.device)

    @contextlib.contextmanager
    def _own_random_state(self) -> Iterator[None]:
        """Run VMAS with this environment's random state, then hand the shared one back."""
        shared = _shared_random_state(import_vmas())
        others = list(shared)
        shared[:] = self._random_state
        try:
            yield
        finally:
            self._random_state = list(shared)
            shared[:] = others

    def _sim_reset(self, mask: Tensor) -> None:
        with self._own_random_state():
            self._sim_reset_own(mask)

    def _sim_reset_own(self, mask: Tensor) -> None:
        if bool(mask.all()) or not self._last_obs:
            self._last_obs = list(self.sim.reset(seed=self._seed))
            self._seed = None
            return
        for b in torch.nonzero(mask).flatten().tolist():
            obs = self.sim.reset_at(b)
            for i, o in enumerate(obs):
                self._last_obs[i] = self._last_obs[i].clone()
                self._last_obs[i][b] = o[b]

    def _sim_step(self, actions: dict[str, Tensor]) -> tuple[Tensor, Tensor, Tensor]:
        flat = [a for g in self._slices for a in actions[g].to(self.sim.device).unbind(1)]
        with self._own_random_state():
            obs, rews, term, trunc, _ = self.sim.step(flat)
        self._last_obs = list(obs)
        return torch.stack(rews, dim=1), term.cpu(), trunc.cpu()

    def _sim_read(self) -> tuple[dict, Tensor, Tensor, Tensor, Tensor]:
        agents = self.sim.agents
        obs = {g: torch.stack(self._last_obs[sl], dim=1) for g, sl in self._slices.items()}
        vel = torch.stack([a.state.vel for a in agents], dim=1)
        pos = torch.stack([a.state.pos for a in agents], dim=1)
        lm = torch.stack([x.state.pos for x in self.sim.world.landmarks], dim=1)
        return obs, vel, pos, lm, self._goal_index()

    def render(self, env_index: int = 0) -> np.ndarray:
        """One RGB frame of environment ``env_index`` (NumPy renderer, no display needed).

        Args:
            env_index (int, default 0): Which environment of the batch.

        Returns:
            np.ndarray: ``uint8`` image ``[700, 700, 3]``.
        """
        entities = list(self.sim.world.landmarks) + list(self.sim.agents)
        pos = np.stack([e.state.pos[env_index].detach().cpu().numpy() for e in entities])
        radius = np.array([e.shape.radius for e in entities])
        color = np.stack([_color(e) for e in entities])
        return draw_circles(pos, radius, color)

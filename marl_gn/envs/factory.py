"""``make_env``: one factory for every MPE task and backend.

Example:
    >>> from marl_gn.envs import make_env
    >>> env = make_env("simple_spread", num_agents=3, num_envs=4, seed=0)
    >>> td = env.rollout(25)
    >>> td.batch_size, td["next", "agents", "node_state"].shape
    (torch.Size([4, 25]), torch.Size([4, 25, 3, 4]))
    >>> bool(td["next", "done"][:, -1].all())
    True
"""

from __future__ import annotations

import torch

from marl_gn.envs.base import MPEEnvBase
from marl_gn.envs.tasks import BACKENDS, get_task


def _check_int(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


def make_env(
    task: str,
    *,
    num_agents: int | None = None,
    backend: str = "pettingzoo",
    num_envs: int = 1,
    max_steps: int = 25,
    seed: int | None = None,
    device: str | torch.device = "cpu",
    **task_kwargs,
) -> MPEEnvBase:
    """Build an MPE task as a batched multi-agent TorchRL environment (continuous actions).

    The output layout is the same for every backend (``marl_gn.keys``, ``docs/envs.md``): one
    group per role (``"agents"`` for simple_spread), each with ``observation``, ``action``,
    ``reward``, ``episode_reward``, ``node_state`` and done flags, plus ``landmark_pos`` and
    ``("metrics", name)`` at the root.

    Args:
        task (str): ``simple_spread``, ``simple_speaker_listener``, ``simple_tag``,
            ``simple_adversary`` or ``simple_push``.
        num_agents (int | None, default None): Task size (simple_spread: agents = landmarks;
            simple_tag: predators; simple_adversary: good agents); ``None`` for the default.
            simple_speaker_listener and simple_push have a fixed size and take ``None``.
        backend (str, default "pettingzoo"): ``"pettingzoo"`` (mpe2, the reference),
            ``"torch"`` (mpe2's semantics as a batched torch simulator, CPU or CUDA) or
            ``"vmas"`` (vectorized, its own semantics, optional dependency).
        num_envs (int, default 1): Environments stepped together; the batch size.
        max_steps (int, default 25): Episode length; episodes end truncated.
        seed (int | None, default None): Seed of the simulator(s).
        device (str | torch.device, default "cpu"): Device of the outputs (and of the torch and
            VMAS simulations).
        **task_kwargs: Passed to the simulator as they are (e.g. ``local_ratio=0.5`` for mpe2;
            the torch backend takes the mpe2 arguments it implements and refuses the others).

    Returns:
        MPEEnvBase: A TorchRL ``EnvBase`` with ``batch_size == [num_envs]``.

    Raises:
        ValueError: Unknown ``task`` or ``backend``; ``num_agents``, ``num_envs`` or
            ``max_steps`` below 1; a ``task_kwargs`` entry the simulator does not accept.
        ImportError: ``backend="vmas"`` and the ``vmas`` package is missing.

    Shapes:
        - ``(group, "observation")``: ``[num_envs, N, obs]``; ``(group, "action")``:
          ``[num_envs, N, act]``; ``(group, "node_state")``: ``[num_envs, N, 4]``
        - ``(group, "reward")`` and group done flags: ``[num_envs, N, 1]``
    """
    spec = get_task(task)
    if backend not in BACKENDS:
        raise ValueError(f"backend: unknown backend {backend!r}; choose one of {list(BACKENDS)}")
    if num_agents is not None or spec.default_num_agents is not None:
        spec.size_kwargs(num_agents, backend)
    _check_int("num_envs", num_envs)
    _check_int("max_steps", max_steps)
    kwargs = dict(
        num_agents=num_agents, num_envs=num_envs, max_steps=max_steps, seed=seed, device=device
    )
    if backend == "vmas":
        from marl_gn.envs.vmas_env import VmasMPEEnv

        return VmasMPEEnv(task, **kwargs, **task_kwargs)
    if backend == "torch":
        from marl_gn.envs.torch_env import TorchMPEEnv

        return TorchMPEEnv(task, **kwargs, **task_kwargs)
    from marl_gn.envs.mpe2_env import MPE2Env

    return MPE2Env(task, **kwargs, **task_kwargs)

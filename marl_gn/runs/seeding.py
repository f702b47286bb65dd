"""One seed for Python, NumPy and torch (environments are seeded by ``make_env``), and blocks that
leave those global streams as they found them."""

from __future__ import annotations

import contextlib
import os
import random
from collections.abc import Iterator

import numpy as np
import torch


def seed_everything(seed: int, *, deterministic: bool = False) -> torch.Generator:
    """Seed Python's ``random``, NumPy and torch (CPU and CUDA) with ``seed``.

    Args:
        seed (int): a non-negative seed.
        deterministic (bool, default False): also make torch use deterministic algorithms
            (``torch.use_deterministic_algorithms``), cuDNN included. Ops without a deterministic
            implementation then raise.

    Returns:
        A ``torch.Generator`` seeded with ``seed``, for code that wants its own stream.

    Example:
        >>> _ = seed_everything(0)
        >>> a = torch.rand(2)
        >>> _ = seed_everything(0)
        >>> torch.equal(a, torch.rand(2))
        True
    """
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    if deterministic:
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    torch.use_deterministic_algorithms(deterministic)
    torch.backends.cudnn.deterministic = deterministic
    torch.backends.cudnn.benchmark = False
    return torch.Generator().manual_seed(seed)


def setup_runtime(config) -> torch.Generator:
    """Apply a recipe's process-wide settings: ``seed``, ``deterministic`` and ``threads``.

    Args:
        config (RecipeConfig): the resolved recipe.

    Returns:
        The generator of :func:`seed_everything`.
    """
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    return seed_everything(config.seed, deterministic=config.deterministic)


@contextlib.contextmanager
def preserved_random_state() -> Iterator[None]:
    """Run a block without changing the global random streams that the rest of a run draws from.

    Python's ``random``, NumPy's global state and torch's CPU generator (and the CUDA generators
    of the devices in use) are saved on entry and restored on exit. Evaluation runs inside it:
    VMAS seeds these global streams at a seeded reset, so without it every evaluation would reset
    the training episodes that follow to one sequence.

    Example:
        >>> _ = seed_everything(0)
        >>> with preserved_random_state():
        ...     _ = seed_everything(123), torch.rand(3), random.random(), np.random.rand()
        >>> a = torch.rand(2)
        >>> _ = seed_everything(0)
        >>> torch.equal(a, torch.rand(2))
        True
    """
    py, np_state = random.getstate(), np.random.get_state()
    devices = list(range(torch.cuda.device_count())) if torch.cuda.is_initialized() else []
    try:
        with torch.random.fork_rng(devices=devices):
            yield
    finally:
        random.setstate(py)
        np.random.set_state(np_state)

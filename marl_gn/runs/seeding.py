"""One seed for Python, NumPy and torch (environments are seeded by ``make_env``), blocks that
leave those global streams as they found them, and the process-wide settings of a run."""

from __future__ import annotations

import contextlib
import importlib.util
import os
import random
import sys
from collections.abc import Iterator

import numpy as np
import torch

from marl_gn.runs.allocator import tune_allocator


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


SEARCHED_MODULES = ("pandas",)
"""Optional modules that tensordict looks up on every ``TensorDictModule`` output
(``TensorDict.from_any`` calls ``importlib.util.find_spec("pandas")``)."""


def mark_absent_modules(names=SEARCHED_MODULES) -> list[str]:
    """Record in ``sys.modules`` that the modules ``names`` that are not installed are absent.

    ``importlib.util.find_spec`` of a module that is not installed searches every entry of
    ``sys.path`` each time it is asked (about 80 us here); tensordict asks it for pandas on every
    ``TensorDictModule`` output, which was 4-6% of a training step without pandas. ``None`` in
    ``sys.modules`` is Python's own marker of a module that cannot be imported: ``find_spec`` then
    answers ``None`` at once and ``import`` raises ``ModuleNotFoundError``, as before. Installed
    modules are left alone. ``name in sys.modules`` is then true (with the value ``None``), and
    processes started later do not inherit the mark (they only search again).

    Args:
        names (Iterable[str], default ("pandas",)): Top-level module names.

    Returns:
        list[str]: The names marked absent by this call.

    Example:
        >>> mark_absent_modules(["numpy"])  # installed: untouched
        []
    """
    marked = []
    for name in names:
        if name not in sys.modules and importlib.util.find_spec(name) is None:
            sys.modules[name] = None  # type: ignore[assignment]
            marked.append(name)
    return marked


def setup_runtime(config) -> torch.Generator:
    """Apply a recipe's process-wide settings: ``seed``, ``deterministic`` and ``threads``,
    :func:`mark_absent_modules` and the C allocator's thresholds
    (:func:`~marl_gn.runs.allocator.tune_allocator`, which changes no number).

    Args:
        config (RecipeConfig): the resolved recipe.

    Returns:
        The generator of :func:`seed_everything`.
    """
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    mark_absent_modules()
    tune_allocator()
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


def random_states(torch_state: torch.Tensor, numpy_state: tuple, python_state: tuple) -> dict:
    """Torch, NumPy (legacy ``RandomState``) and Python random states as plain tensors and
    numbers, which ``weights_only`` loads: the process's (:func:`global_random_states`) or
    those a simulator swaps in (VMAS's, read by ``marl_gn.prediction.checkpoint``)."""
    kind, keys, pos, has_gauss, cached = numpy_state
    version, internal, gauss = python_state
    return {
        "torch": torch_state.clone(),
        "numpy": {
            "kind": kind,
            "keys": torch.from_numpy(np.asarray(keys).astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },
        "python": {"version": version, "internal": list(internal), "gauss": gauss},
    }


def unpack_random_states(state: dict) -> tuple[torch.Tensor, tuple, tuple]:
    """The ``(torch, numpy, python)`` states of what :func:`random_states` returned."""
    n, p = state["numpy"], state["python"]
    keys = n["keys"].numpy().astype(np.uint32)
    numpy_state = (n["kind"], keys, n["pos"], n["has_gauss"], n["cached"])
    return state["torch"], numpy_state, (p["version"], tuple(p["internal"]), p["gauss"])


def global_random_states() -> dict:
    """The process's torch (CPU), NumPy and Python random states (:func:`random_states`): what a
    checkpoint holds to continue every random stream exactly."""
    return random_states(torch.get_rng_state(), np.random.get_state(), random.getstate())


def set_global_random_states(state: dict) -> None:
    """Restore what :func:`global_random_states` returned."""
    torch_state, numpy_state, python_state = unpack_random_states(state)
    torch.set_rng_state(torch_state)
    np.random.set_state(numpy_state)
    random.setstate(python_state)

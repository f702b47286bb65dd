"""Counter-based random numbers for batched resets: one stream per environment, on any device.

The torch backend seeds as the mpe2 backend does: environment ``i`` of a batch seeded with ``s``
draws its worlds from seed ``s + i``, and its ``k``-th reset after seeding is the same whatever
the batch size, the other environments' resets or the device. A draw is a pure function of
``(seed + i, reset count, draw index)``: an integer hash (Wellons' ``lowbias32``, 32-bit
arithmetic on int64 tensors, exact on CPU and CUDA alike), so resets need no generator objects,
no host round trip and no loop over environments.

Example:
    >>> import torch
    >>> rng = BatchRandom(num_envs=3)
    >>> rng.seed(5)
    >>> u = rng.uniform(torch.tensor([True, False, True]), 4)
    >>> u.shape, bool(((0 <= u) & (u < 1)).all())
    (torch.Size([3, 4]), True)
    >>> one = BatchRandom(num_envs=1)
    >>> one.seed(7)  # environment 2 of the batch above has seed 5 + 2
    >>> torch.equal(one.uniform(torch.tensor([True]), 4)[0], u[2])
    True
"""

from __future__ import annotations

import secrets

import torch
from torch import Tensor

_M32 = 0xFFFFFFFF
_GOLDEN = 0x9E3779B9


def _mul32(x: Tensor, c: int) -> Tensor:
    """``x * c mod 2**32`` for ``0 <= x < 2**32``, in 16-bit halves (no int64 overflow)."""
    return (((((x >> 16) * c) & 0xFFFF) << 16) + (x & 0xFFFF) * c) & _M32


def hash32(x: Tensor) -> Tensor:
    """Wellons' ``lowbias32`` integer hash of 32-bit values held in an int64 tensor.

    Args:
        x (Tensor): int64, values in ``[0, 2**32)``.

    Returns:
        Tensor: int64, values in ``[0, 2**32)``, same shape.
    """
    x = x ^ (x >> 16)
    x = _mul32(x, 0x7FEB352D)
    x = x ^ (x >> 15)
    x = _mul32(x, 0x846CA68B)
    return x ^ (x >> 16)


def _combine(a: Tensor, b: Tensor) -> Tensor:
    return hash32(a ^ hash32((b + _GOLDEN) & _M32))


class BatchRandom:
    """Per-environment streams of uniform numbers in ``[0, 1)`` (53 random bits each).

    Args:
        num_envs (int): Batch size ``B``.
        device (str | torch.device, default "cpu"): Where the numbers are made.
    """

    def __init__(self, num_envs: int, device: str | torch.device = "cpu") -> None:
        self.num_envs, self.device = num_envs, torch.device(device)
        self._key = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self._count = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.seed(None)

    def seed(self, seed: int | None) -> None:
        """Environment ``i`` restarts its stream from ``seed + i`` (``None``: a random seed).

        Args:
            seed (int | None): The seed of environment 0.
        """
        if seed is None:
            seed = secrets.randbits(63)
        s = int(seed) % 2**64
        i = torch.arange(self.num_envs, device=self.device)
        lo = (s & _M32) + i
        hi = ((s >> 32) + (lo >> 32)) & _M32
        self._key = _combine(lo & _M32, hi)
        self._count = torch.zeros_like(self._count)

    def uniform(self, mask: Tensor, n: int) -> Tensor:
        """``n`` numbers for each environment; the streams of the masked ones move on.

        Args:
            mask (Tensor): bool ``[B]``: environments whose draw is used (their next reset).
            n (int): Numbers per environment.

        Returns:
            Tensor: float64 ``[B, n]`` in ``[0, 1)``; rows outside ``mask`` are not to be used.
        """
        episode = _combine(self._key, self._count & _M32).unsqueeze(1)  # [B, 1]
        k = torch.arange(2 * n, device=self.device)
        bits = _combine(episode, k)  # [B, 2n] of 32 bits
        high, low = bits[:, 0::2] >> 5, bits[:, 1::2] >> 6  # 27 + 26 bits
        self._count = self._count + mask.to(self.device, torch.long)
        return (high * 2**26 + low).double() / 2**53

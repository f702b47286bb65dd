"""A headless NumPy renderer for particle worlds (used by the VMAS backend).

VMAS draws with pyglet and OpenGL, which needs a display; this draws filled circles with black
borders straight into an array, framed like mpe2's renderer (camera range = largest coordinate).

Example:
    >>> import numpy as np
    >>> frame = draw_circles(
    ...     np.array([[0.0, 0.0], [0.5, 0.5]]), np.array([0.15, 0.05]),
    ...     np.array([[0.35, 0.35, 0.85], [0.25, 0.25, 0.25]]), size=64,
    ... )
    >>> frame.shape, frame.dtype
    ((64, 64, 3), dtype('uint8'))
"""

from __future__ import annotations

import numpy as np


def draw_circles(
    pos: np.ndarray, radius: np.ndarray, color: np.ndarray, *, size: int = 700
) -> np.ndarray:
    """Draw entities as circles on a white square image.

    Args:
        pos (np.ndarray): Entity centres (world units, y up).
        radius (np.ndarray): Entity radii (world units).
        color (np.ndarray): RGB colours in ``[0, 1]``.
        size (int, default 700): Image side in pixels.

    Returns:
        np.ndarray: ``uint8`` image.

    Shapes:
        - pos: ``[E, 2]``; radius: ``[E]``; color: ``[E, 3]``
        - output: ``[size, size, 3]``
    """
    cam = max(float(np.abs(pos).max()), 1e-6) / 0.9
    scale = size / (2 * cam)
    px = (pos[:, 0] + cam) * scale
    py = (cam - pos[:, 1]) * scale
    grid = np.arange(size) + 0.5
    frame = np.full((size, size, 3), 255, np.uint8)
    for x, y, r, c in zip(px, py, radius * scale, color, strict=True):
        d = np.sqrt((grid[None, :] - x) ** 2 + (grid[:, None] - y) ** 2)
        frame[d <= r] = np.clip(np.asarray(c) * 200, 0, 255).astype(np.uint8)
        frame[(d <= r) & (d > r - 1.5)] = 0
    return frame

"""Matplotlib for files: every figure of a run is drawn off screen, with the ``Agg`` backend.

Example:
    >>> plt = pyplot()
    >>> fig, ax = plt.subplots()
    >>> plt.close(fig)
"""

from __future__ import annotations


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive ``Agg`` backend (no display needed).

    Matplotlib is imported here, on first use, so that commands that draw nothing never load it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt

"""Statistics over seeds: the mean and a bootstrap confidence interval.

Runs of one setting differ only by their seed; what a plot or a summary table reports of them is
the mean over seeds and a 95% percentile-bootstrap confidence interval of that mean, computed with
:func:`scipy.stats.bootstrap` (vectorized: a whole learning curve is one call).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
N_RESAMPLES = 2000


class Interval(NamedTuple):
    """Mean over seeds and the bounds of its confidence interval (arrays or floats)."""

    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray


def bootstrap_ci(
    values,
    *,
    axis: int = 0,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = 0,
) -> Interval:
    """Mean of ``values`` along ``axis`` (the seeds) with a percentile-bootstrap interval.

    Args:
        values (array-like): Samples, seeds along ``axis``; every other axis (for example the
            evaluation points of a learning curve) gets its own interval. NaNs are not allowed.
        axis (int, default 0): The seed axis.
        confidence (float, default 0.95): Confidence level of the interval.
        n_resamples (int, default 2000): Bootstrap resamples.
        seed (int, default 0): Seed of the resampling, so that plots and tables are reproducible.

    Returns:
        Interval: ``mean``, ``low``, ``high`` with ``axis`` removed. With a single seed, or
        identical values, the interval is the mean itself.

    Raises:
        ValueError: No samples, NaNs, or ``confidence`` outside (0, 1).

    Example:
        >>> ci = bootstrap_ci([[0.0, 1.0], [1.0, 3.0], [2.0, 5.0]])
        >>> ci.mean.tolist()
        [1.0, 3.0]
        >>> bool((ci.low <= ci.mean).all() and (ci.mean <= ci.high).all())
        True
    """
    x = np.asarray(values, dtype=float)
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if x.ndim == 0 or x.shape[axis] == 0:
        raise ValueError("bootstrap_ci needs at least one sample along the seed axis")
    if np.isnan(x).any():
        raise ValueError("bootstrap_ci got NaN values; drop the missing runs first")
    mean = x.mean(axis=axis)
    if x.shape[axis] == 1:
        return Interval(mean, mean.copy(), mean.copy())
    spread = np.ptp(x, axis=axis)
    res = stats.bootstrap(
        (x,),
        np.mean,
        axis=axis,
        confidence_level=confidence,
        n_resamples=n_resamples,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(seed),
    )
    low = np.where(spread == 0, mean, res.confidence_interval.low)
    high = np.where(spread == 0, mean, res.confidence_interval.high)
    # The percentile interval of the mean always holds the mean; clip float round-off.
    return Interval(mean, np.minimum(low, mean), np.maximum(high, mean))

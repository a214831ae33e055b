"""Intervals for the few-seed comparisons of the lessons.

* ``seed_interval(values)``: the mean over training seeds with a 95 % percentile-bootstrap interval
  (``scipy.stats.bootstrap``). With 3 seeds a bootstrap interval is coarse -- it can never be wider than
  the seeds' own range -- so the lessons print every seed's value beside it.
* ``wilson_interval(successes, n)``: the binomial (Wilson score) interval of one success rate, e.g. one
  seed's rate on 100 held-out forests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def seed_interval(values: Sequence[float], confidence: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """``(mean, low, high)`` over seeds: a percentile bootstrap of the mean; one value gives a zero-width one."""
    x = np.asarray([v for v in values if v is not None and np.isfinite(v)], float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if x.size == 1 or np.all(x == x[0]):
        return mean, mean, mean
    from scipy import stats

    res = stats.bootstrap(
        (x,), np.mean, confidence_level=confidence, method="percentile", n_resamples=10_000, random_state=seed
    )
    return mean, float(res.confidence_interval.low), float(res.confidence_interval.high)


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of a binomial proportion ``successes / n``."""
    if n <= 0:
        return math.nan, math.nan
    from scipy import stats

    z = float(stats.norm.ppf(0.5 + confidence / 2))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def format_interval(mean: float, low: float, high: float, digits: int = 1) -> str:
    """``"18.3 [16.0, 20.1]"``; ``"n/a"`` for a missing value."""
    if not np.isfinite(mean):
        return "n/a"
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"

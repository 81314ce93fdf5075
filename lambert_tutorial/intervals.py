"""95% intervals for the project's figures: a percentile bootstrap (scipy.stats.bootstrap) of a mean over seeds or
over episodes, and Clopper-Pearson for a rate measured on observations."""

from __future__ import annotations

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
RESAMPLES = 9999


def interval(*samples, statistic=None) -> tuple[float, float]:
    """The 95% percentile-bootstrap interval of `statistic` (default: the mean of one sample; the difference of
    means of two independent samples); the statistic itself, twice, where a sample has fewer than 2 values or no
    spread (a resample could not differ). For paired samples pass their differences as one sample."""
    samples = [np.asarray(x, dtype=float) for x in samples]
    if statistic is None:
        statistic = (lambda x, axis=-1: x.mean(axis)) if len(samples) == 1 else \
            (lambda x, y, axis=-1: x.mean(axis) - y.mean(axis))
    point = float(statistic(*samples))
    if any(len(x) < 2 for x in samples) or all(np.ptp(x) == 0 for x in samples):
        return point, point
    result = stats.bootstrap(samples, statistic, confidence_level=CONFIDENCE, n_resamples=RESAMPLES,
                             method="percentile", paired=False, vectorized=True, rng=0)
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def with_interval(value: float, bounds, spec: str = ".2f") -> str:
    """`value [low, high]`, each formatted by `spec`."""
    low, high = bounds
    return f"{value:{spec}} [{low:{spec}}, {high:{spec}}]"


def rate_interval(rate: float, n: int) -> tuple[float, float]:
    """The 95% Clopper-Pearson interval of a rate measured on `n` observations."""
    ci = stats.binomtest(round(rate * n), n).proportion_ci(confidence_level=CONFIDENCE)
    return float(ci.low), float(ci.high)

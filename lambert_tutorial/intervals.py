"""95% intervals for the project's figures, each chosen for the sample it is given.

- Over seeds (a handful of runs): Student t. `seed_interval(a)` is the t interval of a mean, `seed_interval(a, b)`
  Welch's interval of a difference of two independent means, and `seed_interval(a, b, paired=True)` the paired t
  interval of the mean of the differences, for runs that share a seed (lamBERT and w/o ML of one seed start from
  the same network and the same first rollout). Why not the bootstrap: a percentile bootstrap can never be wider
  than the sample's range, and at n = 3 it excludes 0 under the null about one time in five (tests/test_intervals.py
  simulates it); the t intervals hold their 95% at any n when the runs' returns are near normal, and Welch's stays
  at or below its 5% with unequal spreads.
- Over episodes (hundreds of them): a percentile bootstrap (`interval`, scipy.stats.bootstrap), which at such n
  agrees with the normal approximation and needs no assumption about the shape of the returns.
- A rate measured on observations: Clopper-Pearson (`rate_interval`).

`detectable_difference` is the power side of a seed interval: the smallest true difference its test (two-sided, 5%)
finds with 80% probability at the spread the runs showed, what a "level" verdict could have seen.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize, stats

CONFIDENCE = 0.95
POWER = 0.8
RESAMPLES = 9999


def _t_parts(a, b=None, paired: bool = False) -> tuple[float, float, float]:
    """(estimate, its standard error, degrees of freedom) of a mean, a paired or a Welch difference; se nan where
    a sample has fewer than 2 values."""
    a = np.asarray(a, dtype=float)
    if b is None or paired:
        if b is not None and len(a) != len(b):
            raise ValueError(f"paired samples differ in length: {len(a)} and {len(b)}")
        x = a if b is None else a - np.asarray(b, dtype=float)
        n = len(x)
        return float(x.mean()), (float(x.std(ddof=1) / np.sqrt(n)) if n > 1 else np.nan), n - 1.0
    b = np.asarray(b, dtype=float)
    if len(a) < 2 or len(b) < 2:
        return float(a.mean() - b.mean()), np.nan, np.nan
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = float(np.sqrt(va + vb))
    df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1)) if se > 0 else len(a) + len(b) - 2.0
    return float(a.mean() - b.mean()), se, float(df)


def seed_interval(a, b=None, paired: bool = False) -> tuple[float, float]:
    """The 95% t interval of mean(a), of mean(a) - mean(b) (Welch), or with `paired` of mean(a - b); the estimate,
    twice, where a sample has fewer than 2 values or no spread (nothing to draw an interval from)."""
    estimate, se, df = _t_parts(a, b, paired)
    if not se > 0:
        return estimate, estimate
    half = stats.t.ppf(0.5 + CONFIDENCE / 2, df) * se
    return estimate - half, estimate + half


def detectable_difference(a, b=None, paired: bool = False, power: float = POWER) -> float:
    """The smallest true difference (or mean, for one sample) that the two-sided 5% t test of `seed_interval` finds
    with probability `power` at the standard error and degrees of freedom these samples give (non-central t);
    nan where there is no spread to size it by."""
    _, se, df = _t_parts(a, b, paired)
    if not se > 0:
        return float("nan")
    critical = stats.t.ppf(0.5 + CONFIDENCE / 2, df)

    def shortfall(delta: float) -> float:
        shift = delta / se
        wrong_side = stats.nct.cdf(-critical, df, shift)  # nan far in the tail, where it is 0
        return stats.nct.sf(critical, df, shift) + np.nan_to_num(wrong_side) - power

    return float(optimize.brentq(shortfall, 0.0, (critical + 10) * se))


def sign_flip_p(differences) -> float:
    """The exact two-sided sign-flip (paired permutation) test of mean 0: the share of the 2^n sign assignments of
    the paired differences whose mean is at least as far from 0 as the observed one. Assumes only that a
    difference is as likely to have either sign under the null; the decisive experiment's check on its paired t."""
    d = np.asarray(differences, dtype=float)
    if len(d) > 20:
        raise ValueError(f"{len(d)} differences: 2^{len(d)} assignments is too many for the exact test")
    signs = 1 - 2 * ((np.arange(2 ** len(d))[:, None] >> np.arange(len(d))) & 1)  # every assignment of +-1
    means = np.abs(signs @ d) / len(d)
    return float(np.mean(means >= abs(d.mean()) - 1e-12))


def interval(*samples, statistic=None) -> tuple[float, float]:
    """The 95% percentile-bootstrap interval of `statistic` (default: the mean of one sample; the difference of
    means of two independent samples), for samples of hundreds of episodes; the statistic itself, twice, where a
    sample has fewer than 2 values or no spread. Over a few seeds use `seed_interval`."""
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

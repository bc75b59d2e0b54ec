"""95% confidence intervals for the evaluation summary that respect each metric's range.

Success rates (0/1 outcomes) get the Wilson score interval, which stays inside [0, 1] and is
not degenerate when every episode succeeded or failed.

Two policies on the same episodes are compared by the exact two-sided sign test on the episodes
only one of them solved (McNemar's exact test): the episodes both or neither solved say nothing
about which is better, and pairing removes the episodes' own difficulty from the comparison.

Every other metric (ISR in [0, 1]; SoC, makespan, collisions and SoC ratios >= 0) gets the
percentile bootstrap interval of the mean: the 2.5% and 97.5% quantiles of the means of
2,000 resamples (with replacement) of the values. A resample's mean lies between the smallest
and the largest value, so the interval never leaves the observed range, hence never the
metric's bounds (the Student-t interval did: an ISR up to 1.22, a SoC down to -107.7 on
skewed data). The resampling generator is seeded with a constant, so the same values always
give the same interval. Below about ten values the percentile bootstrap is narrower than a
95% interval should be (it cannot reach beyond the values seen); one value has no interval.
"""

from __future__ import annotations

import math
from functools import lru_cache
from statistics import NormalDist
from typing import Sequence

import numpy as np

CONFIDENCE = 0.95
_Z = NormalDist().inv_cdf(0.5 + CONFIDENCE / 2)  # 1.959964...
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


@lru_cache(maxsize=16)
def _resample_weights(n: int) -> np.ndarray:
    """[BOOTSTRAP_RESAMPLES, n]: how often each of n values is drawn in each resample, over n
    (so weights @ values are the resample means); the same for every metric of that size."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    counts = rng.multinomial(n, np.full(n, 1 / n), size=BOOTSTRAP_RESAMPLES)
    weights = counts / n
    weights.flags.writeable = False  # shared by every caller through the cache
    return weights


def mean_interval(values: Sequence[float]) -> tuple[float, float | None, float | None]:
    """(mean, low, high): the seeded percentile bootstrap 95% interval of the mean; low and
    high are None for a single value (nothing to resample)."""
    n = len(values)
    if n == 0:
        raise ValueError("no values to average")
    smallest, largest = min(values), max(values)
    # Summing in floating point can step a hair outside the values (three 0.1 average to
    # 0.10000000000000002); the clips keep mean and interval exactly inside them.
    mean = min(max(math.fsum(values) / n, smallest), largest)
    if n == 1:
        return mean, None, None
    means = _resample_weights(n) @ np.asarray(values, dtype=np.float64)
    tail = (1 - CONFIDENCE) / 2
    low, high = np.clip(np.quantile(means, [tail, 1 - tail]), smallest, largest)
    return mean, float(low), float(high)


def proportion_interval(successes: int, n: int) -> tuple[float, float, float]:
    """(rate, low, high): the Wilson score 95% interval of a success rate."""
    if n <= 0:
        raise ValueError("no trials")
    if not 0 <= successes <= n:
        raise ValueError(f"{successes} successes out of {n} trials")
    rate = successes / n
    z2 = _Z * _Z
    centre = (rate + z2 / (2 * n)) / (1 + z2 / n)
    half = _Z / (1 + z2 / n) * math.sqrt(rate * (1 - rate) / n + z2 / (4 * n * n))
    # At 0 or n successes the bound is exactly 0 or 1; computing it would leave rounding dust.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return rate, low, high


def sign_test(wins: int, losses: int) -> float:
    """The exact two-sided p-value of `wins` against `losses` (the episodes only one of two
    policies solved) under "either is as likely": twice the smaller binomial tail, at most 1."""
    if wins < 0 or losses < 0:
        raise ValueError(f"counts must be non-negative, got {wins} and {losses}")
    n = wins + losses
    tail = sum(math.comb(n, k) for k in range(min(wins, losses) + 1)) / 2**n
    return min(1.0, 2 * tail)

"""Statistics for every success rate we report: Wilson intervals, Fisher's exact test (scipy.stats),
and a hierarchical bootstrap for policy success over seeds and episodes."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

DISTINGUISHABLE = 0.05
"""Two-sided p below which a difference is called distinguishable; at or above it, not distinguishable."""


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial rate, as fractions; (nan, nan) when ``n`` is 0."""
    if n == 0:
        return math.nan, math.nan
    ci = stats.binomtest(int(successes), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def fisher_p(successes_a: int, n_a: int, successes_b: int, n_b: int) -> float:
    """Two-sided p-value of Fisher's exact test that two binomial rates are equal."""
    table = [[successes_a, n_a - successes_a], [successes_b, n_b - successes_b]]
    return float(stats.fisher_exact(table, alternative="two-sided").pvalue)


def rate_text(successes: int, n: int) -> str:
    """``"85 % [77, 91], n = 100"``: the rate and its 95 % Wilson interval, in percent."""
    if n == 0:
        return "n = 0"
    low, high = wilson_interval(successes, n)
    return f"{100 * successes / n:.0f} % [{100 * low:.0f}, {100 * high:.0f}], n = {n}"


def bootstrap_difference_p(
    a: list[list[bool]], b: list[list[bool]], resamples: int = 10_000, seed: int = 0
) -> tuple[float, float]:
    """(mean(b) - mean(a), two-sided p) for success outcomes grouped by policy seed: ``a[s][e]`` is
    episode ``e`` of seed ``s``. A hierarchical bootstrap resamples seeds, then episodes within each
    resampled seed, for both methods; p is twice the smaller tail of the resampled differences
    around 0 (the confidence-interval inversion of the percentile bootstrap), at most 1."""
    rng = np.random.default_rng(seed)

    def resample(groups: list[list[bool]]) -> np.ndarray:
        arrays = [np.asarray(g, dtype=float) for g in groups]
        picks = rng.integers(0, len(arrays), (resamples, len(arrays)))
        means = np.zeros(resamples)
        for j in range(len(arrays)):
            for s, arr in enumerate(arrays):
                rows = picks[:, j] == s
                if rows.any():
                    means[rows] += arr[rng.integers(0, len(arr), (int(rows.sum()), len(arr)))].mean(axis=1)
        return means / len(arrays)

    observed = float(
        np.mean(np.concatenate([np.asarray(g, float) for g in b]))
        - np.mean(np.concatenate([np.asarray(g, float) for g in a]))
    )
    diffs = resample(b) - resample(a)
    if np.all(diffs == 0):
        return observed, 1.0
    return observed, float(min(1.0, 2 * min(np.mean(diffs <= 0), np.mean(diffs >= 0))))


def mean_interval(values: list[float] | np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): the mean with its Student-t interval; the interval is (nan, nan) below two values."""
    x = np.asarray(values, dtype=float)
    if len(x) == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if len(x) < 2:
        return mean, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return mean, mean - half, mean + half


def welch_p(a: list[float] | np.ndarray, b: list[float] | np.ndarray) -> float:
    """Two-sided p-value of Welch's t-test that two means are equal (nan below two values each)."""
    if min(len(a), len(b)) < 2:
        return math.nan
    return float(stats.ttest_ind(np.asarray(a, float), np.asarray(b, float), equal_var=False).pvalue)

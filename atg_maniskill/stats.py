"""Statistics for every success rate we report: Wilson intervals and Fisher's exact test (scipy.stats)."""

from __future__ import annotations

import math

from scipy import stats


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

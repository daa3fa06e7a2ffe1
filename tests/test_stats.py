"""The intervals and tests against cases computed by hand."""

import math

import pytest

from atg_maniskill.stats import bootstrap_difference_p, fisher_p, rate_text, wilson_interval


@pytest.mark.parametrize(
    "k, n, low, high",
    [
        (85, 100, 0.76716, 0.90694),  # centre (0.85 + 1.96^2/200) / (1 + 1.96^2/100), half-width as in Wilson (1927)
        (0, 10, 0.0, 0.27753),  # both ends: 1.96^2/20 / (1 + 1.96^2/10) * 2
        (10, 10, 0.72247, 1.0),
    ],
)
def test_wilson_intervals_match_the_formula_worked_by_hand(k, n, low, high):
    assert wilson_interval(k, n) == pytest.approx((low, high), abs=1e-5)


def test_fisher_p_matches_the_lady_tasting_tea():
    assert fisher_p(3, 4, 1, 4) == pytest.approx(34 / 70, abs=1e-12)  # two-sided: (1 + 16 + 16 + 1) / 70
    assert fisher_p(5, 5, 5, 5) == 1.0


def test_the_bootstrap_finds_no_difference_between_equal_groups_and_a_clear_one_between_opposites():
    same = [[True, False, True, False]] * 3
    assert bootstrap_difference_p(same, same) == (0.0, 1.0)
    diff, p = bootstrap_difference_p([[False] * 10] * 3, [[True] * 10] * 3)
    assert diff == 1.0 and p == 0.0


def test_rate_text_reads_like_a_report():
    assert rate_text(85, 100) == "85 % [77, 91], n = 100"
    assert rate_text(0, 0) == "n = 0"


def test_the_mean_interval_and_welchs_test_match_hand_computed_cases():
    from atg_maniskill.stats import mean_interval, welch_p

    # values 1..5: mean 3, sd sqrt(2.5), t(0.975, 4) = 2.776445 -> half width 2.776445 * 1.581139 / sqrt(5) = 1.963243
    mean, low, high = mean_interval([1, 2, 3, 4, 5])
    assert mean == 3 and low == pytest.approx(3 - 1.963243, abs=1e-6) and high == pytest.approx(3 + 1.963243, abs=1e-6)
    assert mean_interval([7.0])[0] == 7.0 and math.isnan(mean_interval([7.0])[1])
    # Welch: a = 1..5, b = 3..7 -> t = -2 / sqrt(0.5 + 0.5) = -2, df = 8, two-sided p = 0.080516
    assert welch_p([1, 2, 3, 4, 5], [3, 4, 5, 6, 7]) == pytest.approx(0.080516, abs=1e-6)
    assert math.isnan(welch_p([1.0], [2.0, 3.0]))

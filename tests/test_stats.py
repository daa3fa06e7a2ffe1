"""The intervals and tests against cases computed by hand."""

import pytest

from atg_maniskill.stats import bootstrap_difference_p, fisher_p, rate_text, wilson_interval


@pytest.mark.parametrize("k, n, low, high", [
    (85, 100, 0.76716, 0.90694),  # centre (0.85 + 1.96^2/200) / (1 + 1.96^2/100), half-width as in Wilson (1927)
    (0, 10, 0.0, 0.27753),  # both ends: 1.96^2/20 / (1 + 1.96^2/10) * 2
    (10, 10, 0.72247, 1.0),
])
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

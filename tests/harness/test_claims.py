"""The claims table: verdicts from a difference and its p, and Table I's rows from synthetic records."""

import numpy as np
import pytest

from atg_maniskill.harness import campaign
from atg_maniskill.harness.claims import GENERATION, POLICY, SMOOTHNESS, claims_frame, verdict
from atg_maniskill.harness.ledger import make_record, write_record
from atg_maniskill.stats import fisher_p

TASK = "cup_hanging"


@pytest.mark.parametrize(
    "claim, difference, p, expected",
    [
        (POLICY, 20.0, 0.04, "holds"),
        (POLICY, -23.0, 0.007, "opposite, distinguishable"),
        (POLICY, 2.0, 0.73, "not distinguishable (same direction)"),
        (POLICY, -4.0, 0.56, "not distinguishable (opposite direction)"),
        (POLICY, 0.0, 1.0, "not distinguishable (equal)"),
        (POLICY, 5.0, 0.05, "not distinguishable (same direction)"),  # 0.05 itself is not below it
        (SMOOTHNESS, -9.6, 1e-20, "holds"),  # smoother is lower
        (SMOOTHNESS, 3.0, 1e-3, "opposite, distinguishable"),
        (POLICY, np.nan, np.nan, "not measured"),
    ],
)
def test_the_verdict_follows_the_claims_direction_and_p(claim, difference, p, expected):
    assert verdict(claim, difference, p) == expected


def _generation(ledger, gen, attempts, successes, smoothness):
    outcomes = [
        dict(index=i, seed=i, success=i < successes, reason=None, steps=100, skills=[], smoothness=smoothness + i % 3)
        for i in range(attempts)
    ]
    result = dict(attempts=attempts, successes=successes, success_rate=successes / attempts)
    write_record(ledger, make_record(gen, result, outcomes, made={}))


def _evaluation(ledger, job, wins):
    outcomes = [dict(episode=i, seed=i, success_once=w, success_at_end=w, steps=9) for i, w in enumerate(wins)]
    write_record(
        ledger, make_record(job, dict(success_once=float(np.mean(wins)), episodes=len(wins)), outcomes, made={})
    )


def test_table_1s_claims_are_its_two_cells_difference_and_p(tmp_path):
    plan = campaign.table1_plan([TASK])
    made = dict(mimicgen=(108, 100, 60.0, 12), autotrialgen=(102, 100, 6.0, 22))
    for method, (attempts, successes, smoothness, wins) in made.items():
        gen, (evaluation, _) = plan[(TASK, method)]
        _generation(tmp_path, gen, attempts, successes, smoothness)
        _evaluation(tmp_path, evaluation, [True] * wins + [False] * (50 - wins))
    rows = claims_frame(tmp_path).set_index("claim")
    assert set(rows.index) == {POLICY.says, GENERATION.says, SMOOTHNESS.says}  # nothing else has records
    policy, generation, smooth = (rows.loc[c.says] for c in (POLICY, GENERATION, SMOOTHNESS))
    assert policy.task == TASK and policy.favoured.startswith("22/50 = 44.0 %") and policy.against.startswith("12/50")
    assert policy.difference == pytest.approx(20.0) and 0 < policy.p_value < 1
    assert policy.paper_difference == pytest.approx(72.7 - 60.7)  # the paper's Table I
    assert policy.verdict == verdict(POLICY, 20.0, policy.p_value)
    assert generation.favoured.startswith("100/102") and generation.difference == pytest.approx(100 / 1.02 - 100 / 1.08)
    assert generation.p_value == pytest.approx(fisher_p(100, 102, 100, 108))
    assert generation.verdict == "not distinguishable (same direction)"
    assert smooth.difference == pytest.approx(-54.0, abs=0.1) and smooth.verdict == "holds"
    assert "evaluate/" in policy.records and "generate/" in policy.records


def test_a_claim_with_one_side_recorded_has_no_row(tmp_path):
    gen, _ = campaign.table1_plan([TASK])[(TASK, "autotrialgen")]
    _generation(tmp_path, gen, 102, 100, 6.0)
    assert claims_frame(tmp_path).empty

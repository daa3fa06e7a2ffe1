"""``atg selection-report`` on a constructed run: each ratio's argmin, the deciding term and the implied
transition as computed by hand, and the two readings of eq. 1 disagreeing where they should."""

import json

import pytest

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.cli import main as atg
from atg_maniskill.generate.config import TABLE3_RATIOS, SelectionReportConfig
from atg_maniskill.generate.selection import EPS
from atg_maniskill.generate.selection_report import SelectionReportError, load_selections, run_selection_report

# Cup attempt 3 of the issue, in round numbers: A needs a large tool rotation from a good posture, B a
# small one from a worse posture.
A = dict(w=0.20, d_trans=0.1, d_rot=0.98)
B = dict(w=0.15, d_trans=0.1, d_rot=0.07)
ALONE = dict(w=0.25, d_trans=0.2, d_rot=0.5)  # a subtask with one reachable candidate


def printed(w):
    return 1 / ((w + EPS) * kin.MANIPULABILITY_MAX)


def normalized(w):
    return 1 - w / kin.MANIPULABILITY_MAX


def write_run(folder, with_index=True, strategy="weighted"):
    def terms(c):
        t = dict(manip=printed(c["w"]), d_trans=c["d_trans"], d_rot=c["d_rot"])
        return dict(t, w=c["w"]) if with_index else t

    (folder / "attempts").mkdir(parents=True)
    (folder / "run.json").write_text(json.dumps(dict(strategy=strategy, weights=dict(alpha=1.0, beta=1.0))))
    penalties = [{"demo0_sub0": terms(A), "demo1_sub0": terms(B)}, {"demo0_sub1": terms(ALONE)}]
    if strategy != "weighted":
        penalties = [{}, {}]
    outcome = dict(index=0, seed=0, success=True, skills=["demo0_sub0", "demo0_sub1"], penalties=penalties)
    (folder / "attempts" / "000000.json").write_text(json.dumps(outcome))
    (folder / "attempts" / "000000").mkdir()  # a success's episode folder: not an outcome
    return folder


def test_the_hand_computed_choices_shares_and_transitions(tmp_path):
    # By hand: printed, A 13.9 + 1.08 against B 18.5 + 0.17 -> A at 1:1; normalized, A 0.44 + 1.08
    # against B 0.58 + 0.17 -> B. Printed still picks A at 1:5; normalized already B at 5:1.
    assert printed(A["w"]) + 1.08 < printed(B["w"]) + 0.17 and normalized(A["w"]) + 1.08 > normalized(B["w"]) + 0.17
    table = run_selection_report(SelectionReportConfig(write_run(tmp_path / "run"))).set_index(["reading", "ratio"])
    assert (table.selections == 2).all() and (table.contested == 1).all()
    chosen_a = {("printed", r) for r in ("1:5", "1:2", "1:1", "2:1", "5:1", "1:0")} | {("normalized", "1:0")}
    for reading in ("printed", "normalized"):
        for l1, l2 in TABLE3_RATIOS:
            row = table.loc[(reading, f"{l1}:{l2}")]
            picks_a = (reading, f"{l1}:{l2}") in chosen_a
            assert row.changed_vs_1_0_pct == (0 if picks_a else 100)
            assert row.changed_vs_0_1_pct == (100 if picks_a else 0)
            assert row.changed_vs_run_pct == (0 if picks_a else 50)  # of both selections; ALONE never changes
            rot = (A if picks_a else B)["d_rot"] * 180
            assert row.rot_deg_mean == pytest.approx((rot + ALONE["d_rot"] * 180) / 2)
    differs = {r for r in ("1:5", "1:2", "1:1", "2:1", "5:1")}
    for ratio in differs:
        assert table.loc[("normalized", ratio)].changed_vs_other_reading_pct == 100
    assert table.loc[("printed", "0:1")].changed_vs_other_reading_pct == 0
    # printed 1:1: A wins by manipulability 18.51 - 13.91 = 4.60 against rotation 0.07 - 0.98 = -0.91
    row = table.loc[("printed", "1:1")]
    manip, rot = printed(B["w"]) - printed(A["w"]), B["d_rot"] - A["d_rot"]
    assert row.share_manip_pct == pytest.approx(100 * manip / (manip + rot))
    assert row.share_d_rot_pct == pytest.approx(100 * rot / (manip + rot)) and row.share_d_rot_pct < 0
    assert row.decided_by_manip_pct == 100 and row.decided_by_d_rot_pct == 0
    # normalized 1:1: B wins by rotation 0.91 against manipulability 0.44 - 0.58
    row = table.loc[("normalized", "1:1")]
    manip, rot = normalized(A["w"]) - normalized(B["w"]), A["d_rot"] - B["d_rot"]
    assert row.share_d_rot_pct == pytest.approx(100 * rot / (manip + rot)) and row.decided_by_d_rot_pct == 100
    for name in ("csv", "md", "png"):
        assert (tmp_path / "run" / f"selection_report.{name}").stat().st_size > 0


def test_runs_recorded_before_the_index_was_stored_give_the_same_report(tmp_path):
    new = run_selection_report(SelectionReportConfig(write_run(tmp_path / "new"), out=tmp_path / "a"))
    old = run_selection_report(SelectionReportConfig(write_run(tmp_path / "old", with_index=False), out=tmp_path / "b"))
    assert new.round(9).equals(old.round(9))
    sel, _ = load_selections(tmp_path / "old")
    assert sel[0].w == pytest.approx([A["w"], B["w"]])


def test_a_run_without_weighted_terms_is_one_clear_error(tmp_path, capsys):
    run = write_run(tmp_path / "random", strategy="random")
    with pytest.raises(SelectionReportError, match="only --strategy weighted records them"):
        load_selections(run)
    assert atg(["selection-report", str(tmp_path / "nowhere")]) == 2
    assert (
        capsys.readouterr().err.strip()
        == f"error: {tmp_path / 'nowhere'}: no run.json; give a folder written by atg generate"
    )

"""The paper's claims, row by row, held against the committed ledger (issue 31): per claim and task, our
two measurements, their difference with its p-value, the paper's difference, and a verdict computed
from them, so that ``docs/results/claims.md`` says what the records say and changes when they do."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from atg_maniskill.harness import campaign
from atg_maniskill.harness.ablation import ablation_frame
from atg_maniskill.harness.config import PRESETS
from atg_maniskill.harness.table1 import REFERENCE, table1_frame
from atg_maniskill.harness.table3 import table3_generation_frame
from atg_maniskill.stats import DISTINGUISHABLE


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims: what it says, and the sign it predicts for the difference between the
    side it favours and the other (favoured minus against)."""

    says: str
    sign: int


POLICY = Claim("AutoTrialGen's data trains the better policy (Table I)", +1)
GENERATION = Claim("AutoTrialGen generates more successfully (Table I)", +1)
SMOOTHNESS = Claim("AutoTrialGen's demos are smoother (Table I)", -1)
SELECTION = Claim("Weighted selection generates more successfully than random (the ablation)", +1)
RATIO = Claim("λ1 : λ2 = 1 : 1 beats either term alone (Table III)", +1)
CLAIMS = (POLICY, GENERATION, SMOOTHNESS, SELECTION, RATIO)


def verdict(claim: Claim, difference: float, p: float) -> str:
    """``holds`` or ``opposite`` where the difference (favoured minus against) is distinguishable,
    else ``not distinguishable`` with the direction it leans."""
    if np.isnan(difference) or np.isnan(p):
        return "not measured"
    agrees = difference * claim.sign > 0
    if p < DISTINGUISHABLE:
        return "holds" if agrees else "opposite, distinguishable"
    if difference == 0:
        return "not distinguishable (equal)"
    return f"not distinguishable ({'same' if agrees else 'opposite'} direction)"


def _rate(k: int, n: int, low: float, high: float) -> str:
    return f"{k}/{n} = {100 * k / n:.1f} % [{low:.1f}, {high:.1f}]"


def _row(claim: Claim, task: str, measured: str, favoured: str, against: str, difference, p, paper, records) -> dict:
    return dict(
        claim=claim.says,
        task=task,
        measured=measured,
        favoured=favoured,
        against=against,
        difference=difference,
        p_value=p,
        paper_difference=paper,
        verdict=verdict(claim, difference, p),
        records=records,
    )


def _policy(cell) -> str:
    k = round(cell.policy_success * cell.episodes / 100)
    return _rate(k, int(cell.episodes), cell.policy_ci95_low, cell.policy_ci95_high)


def _generated(cell) -> str:
    k = round(cell.generation_success * cell.attempts / 100)
    return _rate(k, int(cell.attempts), cell.generation_ci95_low, cell.generation_ci95_high)


def _counted(cell) -> str:
    """A Table III generation cell, which counts its successes."""
    return _rate(int(cell.successes), int(cell.attempts), cell.ci95_low, cell.ci95_high)


def _smoothness(cell) -> str:
    return f"{cell.smoothness_deg_s:.1f} deg/s [{cell.smoothness_ci95_low:.1f}, {cell.smoothness_ci95_high:.1f}]"


def _table1_rows(preset: str, ledger: Path, ref: pd.DataFrame, policy_only: bool = False) -> list[dict]:
    """Table I's claims at ``preset``; with ``policy_only``, its policy claim alone (its data are a later
    recipe's, whose generation claims are already listed)."""
    frame = table1_frame(campaign.table1_plan(preset=preset), ledger)
    paper_smoothness = ref[(ref.table == "I") & (ref.metric == "smoothness_deg_s")].set_index("method")["value"]
    demos = PRESETS[preset].demos
    rows = []
    if frame.empty:
        return rows
    for task, cells in frame[frame.task != "averaged"].groupby("task", sort=False):
        cells = cells.set_index("method")
        if not {"MimicGen", "AutoTrialGen"} <= set(cells.index):
            continue
        a, m = cells.loc["AutoTrialGen"], cells.loc["MimicGen"]
        records = f"{m.records} {a.records}"
        if a.episodes and m.episodes:
            measured = f"policy success_once, `{preset}` recipe, {a.seeds:.0f} policy seed(s); hierarchical bootstrap"
            paper = a.paper_policy_success - m.paper_policy_success
            rows.append(
                _row(POLICY, task, measured, _policy(a), _policy(m), a.policy_diff_pts, a.p_policy, paper, records)
            )
        if policy_only:
            continue
        measured = f"generation success over the attempts of {demos} demos, `{preset}` data; Fisher"
        paper = a.paper_generation_success - m.paper_generation_success
        rows.append(
            _row(
                GENERATION,
                task,
                measured,
                _generated(a),
                _generated(m),
                a.generation_diff_pts,
                a.p_generation,
                paper,
                records,
            )
        )
        measured = f"mean joint speed per demo, `{preset}` data; Welch (the paper's: over all tasks)"
        paper = paper_smoothness["autotrialgen"] - paper_smoothness["mimicgen"]
        rows.append(
            _row(
                SMOOTHNESS,
                task,
                measured,
                _smoothness(a),
                _smoothness(m),
                a.smoothness_diff,
                a.p_smoothness,
                paper,
                records,
            )
        )
    return rows


def _selection_rows(ledger: Path) -> list[dict]:
    frame, _ = ablation_frame(campaign.ablation_generation_plan(), ledger)
    rows = []
    if frame.empty:
        return rows
    for (task, pipeline), cells in frame.groupby(["task", "pipeline"], sort=False):
        cells = cells.set_index("selection")
        if not {"random", "weighted"} <= set(cells.index):
            continue
        w, r = cells.loc["weighted"], cells.loc["random"]
        rows.append(
            _row(
                SELECTION,
                task,
                f"generation success, {campaign.GENERATION_ATTEMPTS} attempts, {pipeline} pipeline; Fisher",
                _generated(w),
                _generated(r),
                w.selection_effect_pts,
                w.p_selection,
                np.nan,
                f"{r.records} {w.records}",
            )
        )
    return rows


def _ratio_rows(ledger: Path, ref: pd.DataFrame) -> list[dict]:
    reading = "normalized"
    frame = table3_generation_frame(campaign.table3_generation_plan(reading), ledger)
    ref = ref[ref.table == "III"].set_index(["task", "metric"])["value"]
    rows = []
    if frame.empty:
        return rows
    for task, cells in frame.groupby("task", sort=False):
        cells = cells.set_index("ratio")
        if "1:1" not in cells.index:
            continue
        both = cells.loc["1:1"]
        for alone in ("1:0", "0:1"):
            if alone not in cells.index:
                continue
            one = cells.loc[alone]
            group = "long_horizon" if task.startswith("storage_box") else "short_horizon"
            paper = ref.get((group, "lambda_1:1"), np.nan) - ref.get((group, f"lambda_{alone}"), np.nan)
            rows.append(
                _row(
                    RATIO,
                    task,
                    f"generation success at 1:1 against {alone}, {campaign.GENERATION_ATTEMPTS} attempts, "
                    f"eq. 1 read {reading}; Fisher (the paper's: policy success of its task group)",
                    _counted(both),
                    _counted(one),
                    both.generation_success - one.generation_success,
                    one.p_vs_1_1,
                    paper,
                    f"{one.records} {both.records}",
                )
            )
    return rows


def claims_frame(ledger: Path) -> pd.DataFrame:
    """Every claim on every task with records for both of its sides: Table I's three at the campaign's
    recipe and at each earlier one, the ablation's selection effect in either pipeline, and Table III's
    1:1 against either term alone."""
    ref = pd.read_csv(REFERENCE, comment="#")  # the paper's values
    rows, data_listed = [], []
    for preset in (campaign.PRESET, *campaign.EARLIER_PRESETS):
        data = (PRESETS[preset].demos, PRESETS[preset].data)
        rows += _table1_rows(preset, ledger, ref, policy_only=data in data_listed)
        data_listed.append(data)
    rows += [*_selection_rows(ledger), *_ratio_rows(ledger, ref)]
    # a cell two recipes share (a later recipe that changed only another task's data) is listed once
    unique, listed = [], set()
    for row in rows:
        if (key := (row["claim"], row["task"], repr(row["records"]))) not in listed:
            listed.add(key)
            unique.append(row)
    rows = unique
    order = {claim.says: i for i, claim in enumerate(CLAIMS)}
    rows.sort(key=lambda row: order[row["claim"]])  # stable: each claim's rows keep their recipe's order
    columns = ["claim", "task", "measured", "favoured", "against", "difference", "p_value", "paper_difference"]
    return pd.DataFrame(rows, columns=[*columns, "verdict", "records"])

"""``atg selection-report RUN_DIR``: what Table III can and cannot show, from a run's recorded candidates.

Every ``weighted`` attempt records, per subtask, each reachable candidate's selection terms
(``attempts/<i>.json``: ``w``, ``d_trans``, ``d_rot``). From them, with no simulation, this recomputes
the argmin of eq. 4 at every lambda_1 : lambda_2 ratio of Table III under both readings of eq. 1, and
reports per ratio and reading:

- how often the choice changes against pure manipulability (1:0), pure proximity (0:1), the other
  reading, and the run's own recorded choice (0 at the run's own settings: a self-check);
- which term decides: per contested selection, each term's share of the winning margin over the
  runner-up (shares sum to 1; a negative share argued for the runner-up), and the term with the
  largest share;
- the transition each choice implies: translation (m) and rotation (deg) from the commanded tcp pose.

A selection is exact for the state the run was in when it was made. Later subtasks' states follow
from the run's own earlier choices, so for them the other ratios are what that state would choose.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from atg_maniskill.generate.config import MANIP_PENALTIES, TABLE3_RATIOS, SelectionReportConfig
from atg_maniskill.generate.selection import D_ROT_MAX, D_TRANS_MAX, index_from_printed, manipulability_penalty
from atg_maniskill.inputs import InputError, read_json

TERMS = ("manip", "d_trans", "d_rot")


class SelectionReportError(InputError):
    """The run folder holds no recorded weighted-selection terms."""


@dataclass
class Selection:
    """One recorded choice among a subtask's reachable candidates."""

    attempt: int
    subtask: int
    keys: list[str]
    w: np.ndarray
    d_trans: np.ndarray
    d_rot: np.ndarray
    recorded: str | None
    """The key the run chose (None if the attempt ended before executing this subtask)."""


def load_selections(run: Path) -> tuple[list[Selection], dict]:
    """The run's recorded selections (those with at least one reachable candidate) and its weights."""
    run = Path(run)
    config_path = run / "run.json"
    if not config_path.is_file():
        raise SelectionReportError(f"{run}: no run.json; give a folder written by atg generate")
    weights = read_json(config_path, SelectionReportError).get("weights", {})
    reading = weights.get("manip_penalty", "printed")
    selections = []
    for path in sorted((run / "attempts").glob("*.json")):
        if not path.stem.isdigit():
            continue
        outcome = read_json(path, SelectionReportError)
        for k, candidates in enumerate(outcome.get("penalties", [])):
            if not candidates or "d_rot" not in next(iter(candidates.values())):
                continue
            terms = list(candidates.values())
            if all("w" in t for t in terms):
                w = np.array([t["w"] for t in terms])
            elif reading == "printed":
                w = index_from_printed(np.array([t["manip"] for t in terms]))
            else:
                raise SelectionReportError(f"{path}: candidates without the index w in a {reading} run")
            skills = outcome.get("skills", [])
            selections.append(
                Selection(
                    int(path.stem),
                    k,
                    list(candidates),
                    w,
                    np.array([t["d_trans"] for t in terms]),
                    np.array([t["d_rot"] for t in terms]),
                    skills[k] if k < len(skills) else None,
                )
            )
    if not selections:
        raise SelectionReportError(
            f"{run}: no recorded weighted-selection terms in attempts/ (only --strategy weighted records them)"
        )
    return selections, weights


def term_values(sel: Selection, lambdas: tuple[float, float], reading: str, alpha: float, beta: float) -> np.ndarray:
    """(candidates, 3): each candidate's weighted terms of eq. 4 (manip, d_trans, d_rot)."""
    l1, l2 = lambdas
    return np.stack(
        [l1 * manipulability_penalty(sel.w, reading), l2 * alpha * sel.d_trans, l2 * beta * sel.d_rot], axis=1
    )


def totals(
    sel: Selection, lambdas: tuple[float, float], reading: str, alpha: float = 1.0, beta: float = 1.0
) -> np.ndarray:
    """Eq. 4 per candidate, in the very order of operations of ``selection.weighted_penalty``, so that
    near-ties (two grasps a tool roll apart share their manipulability) break as the run broke them."""
    l1, l2 = lambdas
    return l1 * manipulability_penalty(sel.w, reading) + l2 * (alpha * sel.d_trans + beta * sel.d_rot)


def choice(sel: Selection, lambdas: tuple[float, float], reading: str, alpha: float = 1.0, beta: float = 1.0) -> int:
    """Index of the candidate eq. 5 picks (the first of equal totals, as ``select`` does)."""
    return int(np.argmin(totals(sel, lambdas, reading, alpha, beta)))


def margin_shares(
    sel: Selection, lambdas: tuple[float, float], reading: str, alpha: float = 1.0, beta: float = 1.0
) -> np.ndarray | None:
    """Each term's share of the winner's margin over the runner-up, or None (one candidate, or a tie)."""
    if len(sel.keys) < 2:
        return None
    terms = term_values(sel, lambdas, reading, alpha, beta)
    order = np.argsort(totals(sel, lambdas, reading, alpha, beta), kind="stable")
    contributions = terms[order[1]] - terms[order[0]]
    margin = contributions.sum()
    return None if margin <= 0 else contributions / margin


def selection_report(selections: list[Selection], alpha: float = 1.0, beta: float = 1.0) -> pd.DataFrame:
    """One row per reading and Table III ratio (see the module docstring)."""
    contested = [s for s in selections if len(s.keys) > 1]
    picks = {
        (r, lam): np.array([choice(s, lam, r, alpha, beta) for s in selections])
        for r in MANIP_PENALTIES
        for lam in TABLE3_RATIOS
    }
    is_contested = np.array([len(s.keys) > 1 for s in selections])
    recorded = np.array([s.recorded is not None for s in selections])
    rows = []
    for reading in MANIP_PENALTIES:
        other = next(r for r in MANIP_PENALTIES if r != reading)
        for lam in TABLE3_RATIOS:
            pick = picks[(reading, lam)]
            shares = [x for s in contested if (x := margin_shares(s, lam, reading, alpha, beta)) is not None]
            shares = np.array(shares).reshape(-1, len(TERMS))
            chosen_trans = np.array([s.d_trans[i] for s, i in zip(selections, pick)]) * D_TRANS_MAX
            chosen_rot = np.degrees(np.array([s.d_rot[i] for s, i in zip(selections, pick)]) * D_ROT_MAX)
            same_as_run = [s.keys[i] == s.recorded for s, i, has in zip(selections, pick, recorded) if has]

            row = dict(
                reading=reading,
                ratio=f"{lam[0]}:{lam[1]}",
                selections=len(selections),
                contested=int(is_contested.sum()),
                changed_vs_1_0_pct=_changed(pick, picks[(reading, (1, 0))], is_contested),
                changed_vs_0_1_pct=_changed(pick, picks[(reading, (0, 1))], is_contested),
                changed_vs_other_reading_pct=_changed(pick, picks[(other, lam)], is_contested),
                changed_vs_run_pct=100 * float(np.mean(np.logical_not(same_as_run))) if same_as_run else np.nan,
            )
            for t, name in enumerate(TERMS):
                row[f"share_{name}_pct"] = 100 * float(shares[:, t].mean()) if len(shares) else np.nan
            for t, name in enumerate(TERMS):
                row[f"decided_by_{name}_pct"] = (
                    100 * float(np.mean(shares.argmax(axis=1) == t)) if len(shares) else np.nan
                )
            row.update(
                trans_m_mean=float(chosen_trans.mean()),
                rot_deg_mean=float(chosen_rot.mean()),
                rot_deg_p90=float(np.percentile(chosen_rot, 90)),
                rot_over_90_deg_pct=100 * float(np.mean(chosen_rot > 90)),
            )
            rows.append(row)
    return pd.DataFrame(rows)


def plot_selection_report(table: pd.DataFrame, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from atg_maniskill.report import save_figure

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    styles = {"printed": "o-", "normalized": "s--"}
    for reading, rows in table.groupby("reading", sort=False):
        x = list(rows.ratio)
        axes[0].plot(x, rows.changed_vs_1_0_pct, styles[reading], color="C0", label=f"vs 1:0, {reading}")
        axes[0].plot(x, rows.changed_vs_0_1_pct, styles[reading], color="C1", label=f"vs 0:1, {reading}")
        axes[1].plot(x, rows.decided_by_manip_pct, styles[reading], color="C2", label=f"manipulability, {reading}")
        axes[1].plot(
            x,
            rows.decided_by_d_trans_pct + rows.decided_by_d_rot_pct,
            styles[reading],
            color="C3",
            label=f"proximity, {reading}",
        )
        axes[2].plot(x, rows.rot_deg_mean, styles[reading], color="C4", label=f"mean, {reading}")
        axes[2].plot(x, rows.rot_deg_p90, styles[reading], color="C5", label=f"90th percentile, {reading}")
    for ax, ylabel in zip(
        axes, ("choice changed (% of contested)", "deciding term (% of contested)", "rotation of the transition (deg)")
    ):
        ax.set_xlabel("lambda_1 : lambda_2")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def run_selection_report(cfg: SelectionReportConfig) -> pd.DataFrame:
    """Write ``selection_report.csv``, ``.md`` and ``.png``; returns the table."""
    from atg_maniskill.report import write_tables

    selections, weights = load_selections(cfg.run)
    table = selection_report(selections, weights.get("alpha", 1.0), weights.get("beta", 1.0))
    out = Path(cfg.out or cfg.run)
    title = (
        f"{cfg.run}: {len(selections)} selections in {len({s.attempt for s in selections})} attempts, "
        f"{int(table.contested.iloc[0])} with more than one reachable candidate"
    )
    write_tables(table, out, "selection_report", title)
    plot_selection_report(table, title, out / "selection_report.png")
    return table


def _changed(pick: np.ndarray, reference: np.ndarray, is_contested: np.ndarray) -> float:
    """Percent of the contested selections where ``pick`` chose otherwise than ``reference``."""
    return 100 * float(np.mean(pick[is_contested] != reference[is_contested])) if is_contested.any() else 0.0

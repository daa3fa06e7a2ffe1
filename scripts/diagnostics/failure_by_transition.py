"""Generation success against the size of the transitions an attempt made (docs/generation.md).

Each attempt records, per executed subtask, the transition its choice implied (``attempts/<i>.json``:
``transitions``, translation in m and rotation in degrees from the commanded tcp pose to the chosen
segment's start). Pooling the attempts of several runs of one task (e.g. every Table III cell), this
bins attempts by their largest transition rotation and, separately, translation, and gives each bin's
success rate with its 95 % Wilson interval and its failure reasons.

    python scripts/diagnostics/failure_by_transition.py RUN_DIR [RUN_DIR ...] --out results/cup_transitions.md
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from atg_maniskill.stats import wilson_interval

ROTATION_BINS_DEG = (0, 15, 30, 60, 90, 135, 180.01)
TRANSLATION_BINS_M = (0, 0.1, 0.2, 0.3, 0.5, 2.0)


def attempts(runs: list[Path], subtasks: list[int] | None) -> pd.DataFrame:
    """One row per attempt that made a transition into one of ``subtasks`` (default: any): its
    largest such transition and its outcome."""
    rows = []
    for run in runs:
        for path in sorted((run / "attempts").glob("*.json")):
            if not path.stem.isdigit():
                continue
            o = json.loads(path.read_text())
            made = [t for k, t in enumerate(o.get("transitions", [])) if subtasks is None or k in subtasks]
            if not made:
                continue
            rows.append(
                dict(
                    run=run.name,
                    success=o["success"],
                    reason=o.get("reason") or "success",
                    max_rot_deg=max(t["rot_deg"] for t in made),
                    max_trans_m=max(t["trans_m"] for t in made),
                )
            )
    return pd.DataFrame(rows)


def binned(table: pd.DataFrame, column: str, bins: tuple[float, ...], unit: str) -> pd.DataFrame:
    rows = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        part = table[(table[column] >= lo) & (table[column] < hi)]
        if part.empty:
            continue
        k, n = int(part.success.sum()), len(part)
        low, high = wilson_interval(k, n)
        reasons = part[~part.success].reason.value_counts()
        rows.append(
            {
                f"largest transition {unit}": f"{lo:g}-{min(hi, bins[-1]):g}",
                "attempts": n,
                "successes": k,
                "success_pct": 100 * k / n,
                "ci95_low": 100 * low,
                "ci95_high": 100 * high,
                "failures": ", ".join(f"{r} {c}" for r, c in reasons.items()) or "none",
            }
        )
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="generation run folders of one task")
    parser.add_argument(
        "--subtasks",
        type=int,
        nargs="+",
        help="only the transitions into these subtasks "
        "(e.g. 1 for cup hanging's hang, made with the cup in the gripper)",
    )
    parser.add_argument("--out", type=Path, required=True, help="markdown file to write")
    args = parser.parse_args()
    table = attempts(args.runs, args.subtasks)
    which = f"into subtask(s) {', '.join(map(str, args.subtasks))}" if args.subtasks else "into any subtask"
    text = [
        f"{len(table)} attempts with a transition {which}, from {len(args.runs)} runs\n",
        binned(table, "max_rot_deg", ROTATION_BINS_DEG, "rotation (deg)").round(1).to_markdown(index=False),
        "",
        binned(table, "max_trans_m", TRANSLATION_BINS_M, "translation (m)").round(1).to_markdown(index=False),
        "",
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(text))
    print("\n".join(text))


if __name__ == "__main__":
    main()

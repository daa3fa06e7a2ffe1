"""How often each source segment is reachable from the states generation meets (docs/generation.md).

A weighted run records, for every subtask of every attempt, the selection terms of each candidate
whose adapted initiation pose has an IK solution from the current joints (``attempts/<i>.json``:
``penalties``); an unreachable candidate has no entry. So, over a run's attempts, the share of
selections in which a candidate was present is how often that source segment was feasible to start
from the states the run actually met (the tcp and objects wherever the earlier subtasks left them).
This prints, per subtask, each candidate's share and the share of selections in which every
candidate was reachable.

    python scripts/diagnostics/segment_feasibility.py RUN_DIR [RUN_DIR ...] [--out results/feasibility.md]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd


def feasibility(run: Path) -> pd.DataFrame:
    """One row per subtask and candidate: selections seen, share reachable; plus an "all at once" row
    per subtask (every candidate reachable in the same selection)."""
    selections: dict[int, list[set[str]]] = {}
    for path in sorted((run / "attempts").glob("*.json")):
        if path.stem.isdigit():
            for k, terms in enumerate(json.loads(path.read_text()).get("penalties", [])):
                selections.setdefault(k, []).append(set(terms))
    rows = []
    for k, seen in sorted(selections.items()):
        everyone = set().union(*seen)
        for key in sorted(everyone):
            rows.append(
                dict(
                    run=run.name,
                    subtask=k,
                    candidate=key,
                    selections=len(seen),
                    reachable_pct=100 * sum(key in s for s in seen) / len(seen),
                )
            )
        rows.append(
            dict(
                run=run.name,
                subtask=k,
                candidate="all at once",
                selections=len(seen),
                reachable_pct=100 * sum(s == everyone for s in seen) / len(seen),
            )
        )
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="weighted generation run folders")
    parser.add_argument("--out", type=Path, help="also write the table as markdown here")
    args = parser.parse_args()
    table = pd.concat([feasibility(r) for r in args.runs], ignore_index=True)
    text = table.round(1).to_markdown(index=False)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()

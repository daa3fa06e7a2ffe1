"""Plot ``scripts/diagnostics/beverage_failures.py`` results side by side: each policy's descent offsets against the
slot's 3 mm clearance, and its episodes' outcomes (docs/policy.md).

    python scripts/diagnostics/plot_beverage_failures.py A.json B.json --labels "8000 it" "16000 it" \
        --out docs/img/policy/beverage_descent.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from beverage_failures import SLOT_CLEARANCE_MM  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, nargs="+")
    parser.add_argument("--labels", nargs="+", help="one per result (default: the file names)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    labels = args.labels or [p.stem for p in args.results]
    if len(labels) != len(args.results):
        parser.error(f"{len(labels)} labels for {len(args.results)} results")
    results = []
    for path in args.results:
        try:
            result = json.loads(path.read_text())
            if "descent_max_axis_off_mm" not in result["summary"]:
                raise KeyError("summary.descent_max_axis_off_mm")
            results.append(result)
        except (OSError, ValueError, KeyError, TypeError) as e:
            parser.error(f"{path}: not a scripts/diagnostics/beverage_failures.py result ({type(e).__name__}: {e})")
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.6))
    for i, r in enumerate(results):
        offsets = r["summary"]["descent_max_axis_off_mm"]
        left.scatter(offsets, [i] * len(offsets), alpha=0.6)
        if offsets:
            left.plot([r["summary"]["descent_median_mm"]] * 2, [i - 0.3, i + 0.3], color="k")
    left.axvline(SLOT_CLEARANCE_MM, color="tab:red", ls="--", label=f"clearance {SLOT_CLEARANCE_MM:.0f} mm")
    left.set_yticks(
        range(len(results)),
        [
            f"{lab}\n({r['summary']['descended']} of {r['summary']['episodes']} descended)"
            for lab, r in zip(labels, results)
        ],
    )
    left.set_xscale("log")
    left.set_xlabel("can's offset from the slot centre when it comes down (mm, larger axis; bar: median)")
    left.legend(loc="lower right")
    outcomes = list(results[0]["summary"]["outcomes"])
    bottom = [0] * len(results)
    for k in outcomes:
        counts = [r["summary"]["outcomes"][k] for r in results]
        right.barh(range(len(results)), counts, left=bottom, label=k)
        bottom = [b + c for b, c in zip(bottom, counts)]
    right.set_yticks(range(len(results)), labels)
    right.set_xlabel("episodes")
    right.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=3)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

"""Each source demo's closeness to a singularity and to a joint limit (issue 35): the manipulability
along every demo of each dataset and its minimum, and the smallest joint-limit margin
(``demos/kinematic_margins.py``); a JSON report and a figure of manipulability over time.

    python scripts/diagnostics/demo_kinematics.py DATASET [DATASET ...] --labels NAME [NAME ...]
        --out docs/results/demo_kinematics.json [--figure docs/img/demo_manipulability.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.demos.kinematic_margins import demo_margins
from atg_maniskill.files import write_json
from atg_maniskill.report import save_figure


def plot(report: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(3, len(report))
    rows = -(-len(report) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 3.6 * rows), squeeze=False, sharey=True)
    for ax in axes.flat[len(report) :]:
        ax.set_visible(False)
    for ax, (label, demos) in zip(axes.flat, report.items()):
        for d in demos:
            w = [v / kin.MANIPULABILITY_MAX for v in d["manipulability"]]
            ax.plot(w, label=f"demo {d['episode']} ({d['variant']}): min {d['min_manipulability_fraction']:.2f}")
        ax.set(title=label, xlabel="control step", ylim=(0, 1))
        ax.legend(fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("manipulability / P_max")
    fig.tight_layout()
    save_figure(fig, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+", type=Path)
    parser.add_argument("--labels", nargs="+", required=True)
    parser.add_argument("--out", type=Path, required=True, help="JSON report")
    parser.add_argument("--figure", type=Path, help="manipulability over time, one panel per dataset")
    args = parser.parse_args()
    if len(args.labels) != len(args.datasets):
        raise SystemExit("error: give one --labels name per dataset")
    report = {label: demo_margins(folder) for label, folder in zip(args.labels, args.datasets)}
    write_json(args.out, report)
    if args.figure:
        plot(report, args.figure)
    for label, demos in report.items():
        for d in demos:
            print(
                f"{label} demo {d['episode']} ({d['variant']}): min manipulability {d['min_manipulability']:.3f} "
                f"({100 * d['min_manipulability_fraction']:.0f} % of P_max) at step {d['min_manipulability_step']}; "
                f"joint-limit margin {d['joint_limit_margin_rad']:.2f} rad ({d['joint_limit_margin_joint']})"
            )


if __name__ == "__main__":
    main()

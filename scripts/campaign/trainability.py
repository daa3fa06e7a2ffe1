"""What makes generated data trainable (issue 30): one policy per data source and policy seed on
mouse placement and cup hanging, seed 0 of every source before seed 1, each job leaving its ledger
record as soon as it is done (``git add results/ledger`` and commit as they land). The plan is
``campaign.trainability_plan``.

    python scripts/campaign/trainability.py [--tasks ...] [--sources NAME ...] [--dry-run]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from atg_maniskill.harness import campaign
from atg_maniskill.harness.launch import plan, run_jobs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=campaign.TRAINABILITY_TASKS)
    parser.add_argument("--sources", nargs="+", help="only these data sources, in this order (default: all five)")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--cache", type=Path, default=Path("results/cache"))
    parser.add_argument("--ledger", type=Path, default=Path("results/ledger"))
    parser.add_argument("--dry-run", action="store_true", help="list the jobs left, run nothing")
    args = parser.parse_args()
    cells = campaign.trainability_plan(args.tasks)
    if args.sources:  # in the order given
        cells = {(t, s): cells[(t, s)] for s in args.sources for t in args.tasks if (t, s) in cells}
    cfg = campaign.harness_config(args.tasks, args.workers, args.cache, args.ledger)
    for i in range(len(campaign.SEEDS)):
        for (task, source), (_, evals) in cells.items():
            job = evals[i]
            left = len(plan([job], args.cache, args.ledger).run)
            print(f"{task} / {source} / policy seed {job.params['seed']}: {left} jobs to run")
            if left and not args.dry_run:
                run_jobs([job], cfg, f"{task} {source} seed {job.params['seed']}")


if __name__ == "__main__":
    main()

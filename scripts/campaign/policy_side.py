"""The policy side of the results campaign (issue 31): the evaluations of the policy tables, each after
its training, one job at a time, short tasks first and policy seed 0 before 1, each leaving its ledger
record as soon as it is done (``git add results/ledger`` and commit as they land). Two of these may run
at once on one cache: a job the other is building is waited for, not built twice.

    python scripts/campaign/policy_side.py [--tables table1 ablation table3 fig5 table2] [--tasks ...]
        [--seeds 0 1] [--methods autotrialgen mimicgen] [--dry-run] [--accept-rebuilt-elsewhere]
        [--rebuild-successes-only]

``--methods`` keeps Table I's and Table II's cells of those methods (the other tables have their own
cells). The scope is ``atg_maniskill/harness/campaign.py``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from atg_maniskill.cli import JOBS_RESUME_HINT, reported
from atg_maniskill.envs.spec import load_spec, task_names
from atg_maniskill.generate.methods import METHODS
from atg_maniskill.harness import campaign
from atg_maniskill.harness.estimate import describe_plan
from atg_maniskill.harness.jobs import cell_jobs
from atg_maniskill.harness.launch import plan, run_jobs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tables", nargs="+", default=list(campaign.POLICY_PLANS), choices=list(campaign.POLICY_PLANS))
    parser.add_argument("--tasks", nargs="+", default=task_names(), choices=task_names())
    parser.add_argument("--seeds", nargs="+", type=int, default=campaign.SEEDS, choices=campaign.SEEDS)
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    parser.add_argument("--workers", type=int, default=1, help="evaluation workers per job")
    parser.add_argument("--cache", type=Path, default=Path("results/cache"))
    parser.add_argument("--ledger", type=Path, default=Path("results/ledger"))
    parser.add_argument("--dry-run", action="store_true", help="price the jobs left from the ledger; run nothing")
    parser.add_argument("--accept-rebuilt-elsewhere", action="store_true", help=campaign.ACCEPT_REBUILT_HELP)
    parser.add_argument("--rebuild-successes-only", action="store_true", help=campaign.SUCCESSES_ONLY_HELP)
    args = parser.parse_args()
    evaluations = []
    for table in args.tables:
        for cell, value in campaign.POLICY_PLANS[table](args.tasks).items():
            if table in ("table1", "table2") and cell[1] not in args.methods:
                continue
            evaluations += [j for j in cell_jobs(value)[1] if j.params["seed"] in args.seeds]
    order = sorted(
        {j.key: j for j in evaluations}.values(),
        key=lambda j: (load_spec(j.task).horizon != "short", j.params["seed"], j.task),
    )
    cfg = campaign.harness_config(
        args.tasks, args.workers, args.cache, args.ledger, args.accept_rebuilt_elsewhere, args.rebuild_successes_only
    )
    left = plan(order, args.cache, args.ledger).run
    print(f"{len(order)} evaluations; {len(left)} jobs to run, trainings and data included")
    for job in order:
        if job in left:
            print(f"  {job.task} seed {job.params['seed']}: evaluate/{job.key}")
            if not args.dry_run:  # one at a time, so that each record lands as soon as its job is done
                run_jobs([job], cfg, f"{job.task} seed {job.params['seed']}")
    if args.dry_run:
        print(describe_plan(order, args.cache, args.ledger, "what they take"))


if __name__ == "__main__":
    sys.exit(reported(main, JOBS_RESUME_HINT))

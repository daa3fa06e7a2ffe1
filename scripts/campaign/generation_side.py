"""The generation side of the results campaign (issue 31), job by job, short tasks first, each leaving
its ledger record as soon as it is done (``git add results/ledger`` and commit as they land).

``--part data``: the skills, generate and expert jobs that the campaign's policy tables read (Table
I, the ablation's policy cells, Table III's policy ratios, Fig. 5, Table II); they do not depend on
the policy recipe, so they can run before it is settled. ``--part tables``: the generation-side
ablation and Table III (both readings) at 100 attempts per cell. ``--part selection``: issue 35's
2 x 2 ablation from paper-style source demos in the wide layout range
(``campaign.selection_study_plan``); ``--part selection-stop``: the same in the twin with a protective
stop near singularities (``campaign.PROTECTIVE_STOP``). The scope is ``atg_maniskill/harness/campaign.py``.

    python scripts/campaign/generation_side.py [--part data|tables|selection|selection-stop] [--tasks ...]
        [--dry-run] [--accept-rebuilt-elsewhere] [--rebuild-successes-only]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from atg_maniskill.cli import JOBS_RESUME_HINT, reported
from atg_maniskill.envs.spec import load_spec, task_names
from atg_maniskill.harness import campaign
from atg_maniskill.harness.estimate import describe_plan
from atg_maniskill.harness.launch import plan, run_jobs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", default="data", choices=["data", "tables", "selection", "selection-stop"])
    parser.add_argument("--tasks", nargs="+", default=task_names())
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cache", type=Path, default=Path("results/cache"))
    parser.add_argument("--ledger", type=Path, default=Path("results/ledger"))
    parser.add_argument("--dry-run", action="store_true", help="price the jobs left from the ledger; run nothing")
    parser.add_argument("--accept-rebuilt-elsewhere", action="store_true", help=campaign.ACCEPT_REBUILT_HELP)
    parser.add_argument("--rebuild-successes-only", action="store_true", help=campaign.SUCCESSES_ONLY_HELP)
    args = parser.parse_args()
    short_first = sorted(args.tasks, key=lambda t: (load_spec(t).horizon != "short", t))
    cfg = campaign.harness_config(
        short_first, args.workers, args.cache, args.ledger, args.accept_rebuilt_elsewhere, args.rebuild_successes_only
    )
    jobs_of = dict(
        data=campaign.data_jobs,
        tables=campaign.generation_side_jobs,
        selection=lambda tasks: [gen for gen, _ in campaign.selection_study_plan(tasks).values()],
        **{"selection-stop": lambda tasks: [gen for gen, _ in campaign.selection_study_plan(tasks, True).values()]},
    )[args.part]
    if args.dry_run:  # one table for every task (it groups by task): the ledger read once
        jobs = [job for task in short_first for job in jobs_of([task])]
        print(describe_plan(jobs, args.cache, args.ledger, f"--part {args.part}"))
        return
    for task in short_first:
        jobs = jobs_of([task])
        print(f"{task}: {len(jobs)} jobs, {len(plan(jobs, args.cache, args.ledger).run)} to run")
        for job in jobs:  # one at a time, so that each record lands as soon as its job is done
            run_jobs([job], cfg, f"{task} {job.kind}")


if __name__ == "__main__":
    sys.exit(reported(main, JOBS_RESUME_HINT))

"""The generation side of the results campaign (issue 31): every skills, generate and expert job that
Table I, the ablation, Table III (policy ratios) and Fig. 5 plan at a preset, run short tasks first,
each leaving its ledger record. It does not depend on the policy recipe, so it can run before the
recipe is settled; the tables' policy jobs later find these datasets' records (and rebuild the
datasets from their keys where the cache lacks them).

    python scripts/campaign/generation_side.py --preset cpu [--tasks ...] [--dry-run]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from atg_maniskill.envs.spec import load_spec, task_names
from atg_maniskill.harness.ablation import ablation_jobs
from atg_maniskill.harness.config import AblationConfig, Fig5Config, HarnessConfig, Table1Config, Table3Config
from atg_maniskill.harness.fig5 import fig5_jobs
from atg_maniskill.harness.jobs import Job
from atg_maniskill.harness.launch import plan, run_jobs
from atg_maniskill.harness.table1 import table1_jobs
from atg_maniskill.harness.table3 import table3_jobs

DATA_KINDS = ("skills", "generate", "expert")
TABLE3_POLICY_RATIOS = ["0:1", "1:1", "1:0"]
TABLE3_POLICY_TASKS = ["button_pressing", "mouse_placement", "cup_hanging", "storage_box_t0"]
ABLATION_POLICY_TASKS = ["mouse_placement", "cup_hanging"]
FIG5_SIZES = [50, 100, 300]


def datasets(preset: str, tasks: list[str]) -> list[Job]:
    """The data jobs the campaign's tables plan, without duplicates, in the planners' order."""
    evaluations: list[Job] = []
    for _, evals in table1_jobs(Table1Config(preset=preset, tasks=tasks)).values():
        evaluations += evals
    for _, evals in ablation_jobs(
        AblationConfig(preset=preset, tasks=[t for t in tasks if t in ABLATION_POLICY_TASKS])
    ).values():
        evaluations += evals
    t3 = Table3Config(preset=preset, tasks=[t for t in tasks if t in TABLE3_POLICY_TASKS], ratios=TABLE3_POLICY_RATIOS)
    for _, evals in table3_jobs(t3).values():
        evaluations += evals
    for evals in fig5_jobs(
        Fig5Config(preset=preset, tasks=[t for t in tasks if t in Fig5Config().tasks], sizes=FIG5_SIZES)
    ).values():
        evaluations += evals
    seen, out = set(), []

    def visit(job: Job) -> None:
        for need in job.needs:
            visit(need)
        if job.kind in DATA_KINDS and job.key not in seen:
            seen.add(job.key)
            out.append(job)

    for e in evaluations:
        visit(e)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="cpu", choices=["smoke", "cpu", "paper"])
    parser.add_argument("--tasks", nargs="+", default=task_names())
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cache", type=Path, default=Path("results/cache"))
    parser.add_argument("--ledger", type=Path, default=Path("results/ledger"))
    parser.add_argument("--dry-run", action="store_true", help="list the jobs left, run nothing")
    args = parser.parse_args()
    short_first = sorted(args.tasks, key=lambda t: (load_spec(t).horizon != "short", t))
    cfg = HarnessConfig(
        preset=args.preset, tasks=short_first, workers=args.workers, cache=args.cache, ledger=args.ledger
    )
    for task in short_first:
        jobs = datasets(args.preset, [task])
        print(f"{task}: {len(jobs)} data jobs, {len(plan(jobs, args.cache, args.ledger).run)} to run")
        if not args.dry_run:
            for job in jobs:  # one at a time, so that each record lands as soon as its job is done
                run_jobs([job], cfg, f"{task} {job.kind}")


if __name__ == "__main__":
    main()

"""Issue 30's policy comparisons, job by job, each leaving its ledger record as soon as it is done (``git add
results/ledger`` and commit as they land): ``trainability``, one policy per data source on mouse placement
and cup hanging (``campaign.trainability_plan``); ``levers``, ``levers_cpu_v2``, ``levers_cpu_v3`` and
``levers_cpu_v4``, each lever of the ``cpu-v1`` to ``cpu-v4`` policy recipes against that recipe on its task
(``campaign.lever_plan``; ``levers_cpu_v3`` and ``levers_cpu_v4`` were each ``levers_cpu`` while their
recipe was ``cpu``). Seed 0 of
every variant runs before seed 1. A data source whose demos come out another source's own (within
``campaign.SAME_DEMOS_TOLERANCE``; the baseline's, or those of the ``--compare-with`` sources) is generated
and not trained: its policy would be that source's.

    python scripts/campaign/policy_comparisons.py trainability|levers|levers_cpu_v2|levers_cpu_v3|levers_cpu_v4
        [--tasks ...]
        [--variants NAME ...] [--seeds N ...] [--compare-with SOURCE ...] [--dry-run] [--accept-rebuilt-elsewhere]
        [--rebuild-successes-only] [--data-only]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from functools import partial
from pathlib import Path

from atg_maniskill.cli import JOBS_RESUME_HINT, reported
from atg_maniskill.demos.dataset_reader import demo_difference, read_dataset
from atg_maniskill.harness import campaign
from atg_maniskill.harness.config import HarnessConfig
from atg_maniskill.harness.jobs import Job
from atg_maniskill.harness.launch import plan, run_jobs

PLANS = {
    "trainability": campaign.trainability_plan,
    **{name: partial(campaign.lever_plan, preset) for preset, name in campaign.LEVER_TABLES.items()},
}
COMPARISON_FOLDER = "comparisons"
"""Under the cache: the data the sources are compared with, with its own throwaway ledger."""


def same_demos_as_another(
    cells: dict, task: str, variant: str, cfg: HarnessConfig, compare_with: list[str]
) -> tuple[str, float] | None:
    """For a trainability source: the first of the ``compare_with`` sources of its task whose demos it
    repeats within ``campaign.SAME_DEMOS_TOLERANCE``, with their largest difference; None when it
    repeats none. The source is generated first. The sources it is compared with are built in this
    machine's scratch cache and ledger (``COMPARISON_FOLDER``), never held against their records:
    only data made by one machine can be the same bit for bit, and another machine's simulation
    differs from this one's in the last digits (docs/reproducing.md)."""
    sources = campaign.trainability_plan([task])
    gen: Job = cells[(task, variant)][0]
    run_jobs([gen], cfg, f"{task} {variant} data", artifacts=True)
    _, theirs = read_dataset(gen.folder(Path(cfg.cache)))
    scratch = replace(
        cfg, cache=Path(cfg.cache) / COMPARISON_FOLDER, ledger=Path(cfg.cache) / COMPARISON_FOLDER / "ledger"
    )
    for name in compare_with:
        other: Job = sources[(task, name)][0]
        if other.key == gen.key:
            continue
        run_jobs([other], scratch, f"{task} {name} data, to compare", artifacts=True)
        difference = demo_difference(read_dataset(other.folder(Path(scratch.cache)))[1], theirs)
        if difference is not None and difference < campaign.SAME_DEMOS_TOLERANCE:
            return name, difference
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("table", choices=sorted(PLANS))
    parser.add_argument("--tasks", nargs="+", help="only these tasks")
    parser.add_argument("--variants", nargs="+", help="only these data sources or levers, in this order")
    parser.add_argument("--seeds", nargs="+", type=int, help="only these policy seeds")
    parser.add_argument(
        "--compare-with",
        nargs="+",
        default=[campaign.TRAINABILITY_BASELINE],
        metavar="SOURCE",
        help="trainability: before training a source, compare its demos with these sources' (default: the "
        "baseline), and train it only if it repeats none of them",
    )
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--cache", type=Path, default=Path("results/cache"))
    parser.add_argument("--ledger", type=Path, default=Path("results/ledger"))
    parser.add_argument("--dry-run", action="store_true", help="list the jobs left, run nothing")
    parser.add_argument("--accept-rebuilt-elsewhere", action="store_true", help=campaign.ACCEPT_REBUILT_HELP)
    parser.add_argument("--rebuild-successes-only", action="store_true", help=campaign.SUCCESSES_ONLY_HELP)
    parser.add_argument(
        "--data-only",
        action="store_true",
        help="only put each source's data in the cache (a recorded one is rebuilt and held against its "
        "record), as the data check and dataset_profile.py read it; train nothing",
    )
    args = parser.parse_args()
    cells = {k: v for k, v in PLANS[args.table]().items() if not args.tasks or k[0] in args.tasks}
    if args.variants:
        known = sorted({name for _, name in cells})
        if unknown := [name for name in args.variants if name not in known]:
            parser.error(f"unknown {args.table} variant(s) {unknown}; known: {known}")
        cells = {k: cells[k] for name in args.variants for k in cells if k[1] == name}
    sources = {name for _, name in campaign.trainability_plan()}
    if args.table == "trainability" and (unknown := sorted(set(args.compare_with) - sources)):
        parser.error(f"unknown --compare-with source(s) {unknown}; known: {sorted(sources)}")
    if not cells:
        parser.error(f"no {args.table} cells on tasks {args.tasks}")
    cfg = campaign.harness_config(
        sorted({t for t, _ in cells}),
        args.workers,
        args.cache,
        args.ledger,
        args.accept_rebuilt_elsewhere,
        args.rebuild_successes_only,
    )
    if args.data_only:
        gens = list({gen.key: gen for gen, _ in cells.values()}.values())
        print(f"{len(plan(gens, args.cache, args.ledger, artifacts=True).run)} jobs to run for the data")
        if not args.dry_run:
            run_jobs(gens, cfg, "data", artifacts=True)
        return
    for i in range(max(len(evals) for _, evals in cells.values())):
        for (task, variant), (_, evals) in cells.items():
            if i >= len(evals):
                continue
            job = evals[i]
            if args.seeds is not None and job.params["seed"] not in args.seeds:
                continue
            left = len(plan([job], args.cache, args.ledger).run)
            print(f"{task} / {variant} / policy seed {job.params['seed']}: {left} jobs to run")
            same = None
            if left and args.table == "trainability" and not args.dry_run:
                same = same_demos_as_another(cells, task, variant, cfg, args.compare_with)
            if same is not None:
                print(f"  not trained: its demos are those of {same[0]!r} within {same[1]:.2g}")
            elif left and not args.dry_run:
                run_jobs([job], cfg, f"{task} {variant} seed {job.params['seed']}")


if __name__ == "__main__":
    sys.exit(reported(main, JOBS_RESUME_HINT))

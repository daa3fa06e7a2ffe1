"""What a harness command would run and about how long it would take, from the ledger alone (the
table commands' ``--dry-run``, the campaign scripts' too). A job that must run is priced at the median
pace of the ledger's records of its kind on its task, per unit of the work its time scales with (a
generated demo, a training iteration, an evaluation episode); a recorded job rebuilt for its
artifacts, at its own record's wall time. The paces are the recording machines', so the estimate is
only as good as the likeness of this machine and its load to theirs."""

from __future__ import annotations

import statistics
from collections import defaultdict
from pathlib import Path

from atg_maniskill.harness.jobs import Job
from atg_maniskill.harness.launch import plan
from atg_maniskill.harness.ledger import LedgerError, job_of, read_ledger

KIND_ORDER = ("skills", "expert", "generate", "train", "evaluate")
"""The order jobs of each kind run in (a kind's inputs are of the kinds before it)."""


def work_units(job: Job) -> float:
    """How much work a job is, in the unit its time scales with."""
    if job.kind == "train":
        return float(job.params["policy"]["iters"])
    if job.kind == "evaluate":
        return float(job.params["episodes"])
    if job.kind in ("generate", "expert"):
        return float(job.params["num"])
    return 1.0


def ledger_paces(records: dict[str, dict]) -> dict[tuple[str, str], list[float]]:
    """(kind, task) -> seconds per work unit of each record with a wall time."""
    paces: dict[tuple[str, str], list[float]] = defaultdict(list)
    for name, record in records.items():
        wall_s = record["made"].get("wall_s")
        if wall_s is None:  # recorded from a cache entry made without the ledger
            continue
        try:
            job = job_of(name, records)
        except LedgerError:  # an input's record is missing: its task cannot be read
            continue
        paces[(job.kind, job.task)].append(wall_s / work_units(job))
    return paces


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def describe_plan(jobs: list[Job], cache: Path, ledger: Path, title: str) -> str:
    """The jobs that running ``jobs`` takes (``launch.plan``), by kind and task, each priced from the
    ledger, and their total."""
    records = read_ledger(ledger)
    paces = ledger_paces(records)
    todo = plan(jobs, cache, ledger)
    groups: dict[tuple[str, str], list[float | None]] = defaultdict(list)
    rebuilds = 0
    for job in todo.run:
        record = records.get(f"{job.kind}/{job.key}")
        rebuilds += record is not None
        own = record["made"].get("wall_s") if record is not None else None
        known = paces.get((job.kind, job.task))
        estimate = statistics.median(known) * work_units(job) if known else None
        groups[(job.kind, job.task)].append(own if own is not None else estimate)
    rebuilt = f", {rebuilds} of them recorded jobs rebuilt for their artifacts" if rebuilds else ""
    done = len(todo.order) - len(todo.run)
    lines = [f"{title}: {len(todo.order)} jobs, {done} done, {len(todo.run)} to run{rebuilt}"]
    if not todo.run:
        return "\n".join(lines)
    width = max(len(task) for _, task in groups)
    lines.append(f"  {'kind':9s}{'task':{width + 2}s}{'jobs':>5s}  time (the ledger's pace)")
    unpriced = 0
    for kind, task in sorted(groups, key=lambda g: (KIND_ORDER.index(g[0]), g[1])):
        times = groups[(kind, task)]
        priced = [t for t in times if t is not None]
        unpriced += len(times) - len(priced)
        cost = _duration(sum(priced)) if priced else "unknown: no record of this kind on this task"
        if priced and len(priced) < len(times):
            cost += f" for {len(priced)} of them; the rest unknown"
        lines.append(f"  {kind:9s}{task:{width + 2}s}{len(times):5d}  {cost}")
    if unpriced == len(todo.run):
        lines.append("no estimate: the ledger has no record of these kinds of job on these tasks")
    else:
        total = sum(t for times in groups.values() for t in times if t is not None)
        unknown = f", and {unpriced} more of unknown cost" if unpriced else ""
        lines.append(f"about {_duration(total)} one job at a time{unknown}")
    return "\n".join(lines)

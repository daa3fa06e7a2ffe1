"""Progress records: what a generation job still running has done, kept in the ledger so that it
survives the machine.

A generation of a long task (T2: hundreds of attempts at 30 to 60 s each) outlasts a session, and the
cache that holds its attempts dies with the machine. While the job runs, its committed attempts are
written every ``PROGRESS_EVERY_S`` seconds (and once more when it stops) to
``<ledger>/progress/generate/<key>.json``: the indices of its successes, its attempting time so far,
where it was made, its settings (``run``), and each failure's outcome (``outcomes``, one per line). Committed with the
ledger, the record lets the job resume on a fresh machine (``adopt_progress``): its failures are
adopted into the empty cache folder, and only its successes, whose episodes are heavy and not kept,
run again. Attempts are seeded by their index, so a success reruns as itself; on another machine's
simulation it may come out otherwise, and then that machine's outcome is the one kept. The job's
final record replaces its progress record, names how many attempts it adopted and where they were
made (``made.adopted``), and is checked like any other. Table commands never read progress records.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from atg_maniskill.files import write_text
from atg_maniskill.harness.jobs import Job, cached_result
from atg_maniskill.harness.ledger import dumps
from atg_maniskill.inputs import InputError, read_json, require

PROGRESS = "progress"
"""``<ledger>/progress/<kind>/<key>.json``: the progress record of a job not finished yet."""
PROGRESS_EVERY_S = 300.0
"""How often a running generation's progress record is rewritten: a few rewrites per session-hour,
each a fraction of a second for a thousand attempts."""
KEPT_KINDS = ("generate",)
"""The kinds whose progress is kept: a training's saved state is a checkpoint (megabytes, not a record),
and an evaluation takes minutes."""


class ProgressError(InputError):
    """A progress record that is unreadable or not the record of the job it is filed under."""


def progress_path(ledger: Path, job: Job) -> Path:
    return Path(ledger) / PROGRESS / job.kind / f"{job.key}.json"


def save_progress(job: Job, cache: Path, ledger: Path, made: dict[str, Any], wall_s: float) -> int:
    """Write the job's progress record from its cache folder: its failed attempts' outcomes (without
    their per-step joint speeds, which only successes' smoothness reads) and its successes' indices,
    with ``wall_s`` attempting seconds. Returns the attempts it holds; a folder that holds none
    leaves the record as it was."""
    from atg_maniskill.generate.store import committed_outcomes, run_settings

    try:
        outcomes = committed_outcomes(job.folder(cache))
        run = run_settings(job.folder(cache)) if outcomes else None
    except InputError:  # an attempt being set aside by the run itself: the next snapshot has it
        return 0
    if not outcomes:
        return 0
    record = dict(
        kind=job.kind,
        key=job.key,
        params=job.params,
        attempts=len(outcomes),
        successes=[o["index"] for o in outcomes if o["success"]],
        wall_s=round(wall_s, 1),
        made=made,
        run=run,
        outcomes=[{k: v for k, v in o.items() if k != "vel_change_deg_s"} for o in outcomes if not o["success"]],
    )
    write_text(progress_path(ledger, job), dumps(record))
    return len(outcomes)


def read_progress(ledger: Path, job: Job) -> dict | None:
    """The job's progress record, checked against the job, or None when it has none."""
    path = progress_path(ledger, job)
    if not path.is_file():
        return None
    record = read_json(path, ProgressError)
    require(
        record,
        path,
        {
            "kind": str,
            "key": str,
            "params": dict,
            "successes": list,
            "outcomes": list,
            "run": dict,
            "wall_s": (int, float),
        },
        ProgressError,
    )
    if record["key"] != job.key or record["params"] != job.params:
        raise ProgressError(f"{path}: the progress record of another job")
    return record


def adopt_progress(job: Job, cache: Path, ledger: Path) -> dict[str, Any] | None:
    """Resume a generation from its progress record made elsewhere: adopt its failures into the job's
    cache folder when that holds no attempts yet (``store.adopt_failures``). Returns what goes into the
    final record's ``made.adopted`` (attempts adopted, and the commit and environment they were made
    at), or None when nothing was adopted."""
    if job.kind not in KEPT_KINDS:
        return None
    record = read_progress(ledger, job)
    if record is None:
        return None
    from atg_maniskill.generate.store import adopt_failures

    adopted = adopt_failures(job.folder(cache), record["run"], record["outcomes"], record["wall_s"])
    if not adopted:
        return None
    made = record.get("made") or {}
    print(
        f"{job.kind} job {job.key}: resumed from its progress record ({adopted} failed attempts adopted, "
        f"{len(record['successes'])} successes to run again)",
        flush=True,
    )
    return dict(attempts=adopted, commit=made.get("commit"), environment=made.get("environment"))


@contextmanager
def kept_progress(
    job: Job, cache: Path, ledger: Path, made: dict[str, Any], earlier_s: float, every_s: float = PROGRESS_EVERY_S
) -> Iterator[None]:
    """Keep the job's progress record while the block runs it: rewritten every ``every_s`` seconds by a
    thread, once more when the block stops without a result, and removed once the job has one (its
    final record replaces it). ``earlier_s`` is the attempting time earlier runs spent on it."""
    if job.kind not in KEPT_KINDS:
        yield
        return
    started = time.perf_counter()
    stop = threading.Event()

    def snapshot() -> None:
        save_progress(job, cache, ledger, made, earlier_s + time.perf_counter() - started)

    def keep() -> None:
        while not stop.wait(every_s):
            snapshot()

    thread = threading.Thread(target=keep, name=f"progress {job.key}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        if cached_result(job, cache) is None:
            snapshot()
        else:
            progress_path(ledger, job).unlink(missing_ok=True)

"""Progress records: what a generation job still running has done, kept in the ledger so that it
survives the machine.

A generation of a long task (T2: hundreds of attempts at 30 to 60 s each) outlasts a session, and the
cache that holds its attempts dies with the machine. While the job runs, its committed attempts are
written every ``PROGRESS_EVERY_S`` seconds (and once more when it stops) to
``<ledger>/progress/generate/<key>.json``: the indices of its successes, its attempting time so far,
where it was made, and each failure's outcome (``outcomes``, one per line). Committed with the
ledger, the record lets the job resume on a fresh machine (``prepare_adoption``): its failures are
adopted into the empty cache folder, and only its successes, whose episodes are heavy and not kept,
run again. Attempts are seeded by their index, so a success reruns as itself; on another machine's
simulation it may come out otherwise, and then that machine's outcome is the one kept. The job's
final record replaces its progress record, names how many attempts it adopted and where they were
made (``made.adopted``), and is checked like any other. Table commands never read progress records.
A recorded generation rebuilt for its data may adopt its record's failures the same way
(``HarnessConfig.rebuild_successes_only``).
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from atg_maniskill.files import write_text
from atg_maniskill.harness.jobs import Job, adoption_path, cached_result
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
    from atg_maniskill.generate.store import committed_outcomes

    try:
        outcomes = committed_outcomes(job.folder(cache))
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
        {"kind": str, "key": str, "params": dict, "successes": list, "outcomes": list, "wall_s": (int, float)},
        ProgressError,
    )
    if record["key"] != job.key or record["params"] != job.params:
        raise ProgressError(f"{path}: the progress record of another job")
    return record


def prepare_adoption(job: Job, cache: Path, ledger: Path, from_record: bool = False) -> dict[str, Any] | None:
    """Let a generation whose cache folder holds no attempts adopt the failed attempts made elsewhere:
    those of its progress record (a run stopped on another machine), or, with ``from_record``, those of
    its own ledger record (a recorded job rebuilt for its data, which then reruns only its successes
    and is held against its record on those alone). Writes them to ``adoption_path`` for the job to
    commit; returns what goes into the job's final record's ``made.adopted`` (the attempts adopted, the
    seconds they cost, the commit and environment they were made at), or None."""
    if job.kind not in KEPT_KINDS:
        return None
    from atg_maniskill.generate.store import holds_attempts

    adoption_path(job, cache).unlink(missing_ok=True)
    if holds_attempts(job.folder(cache)):
        return None
    source = read_progress(ledger, job)
    if source is None and from_record:
        from atg_maniskill.harness.ledger import find_record

        record = find_record(ledger, job)
        if record is not None:  # its own time is the rebuild's: the record's was spent elsewhere
            source = dict(record, wall_s=0.0, successes=[o["index"] for o in record["outcomes"] if o["success"]])
    if source is None:
        return None
    failures = [o for o in source["outcomes"] if not o["success"]]
    if not failures:
        return None
    write_text(adoption_path(job, cache), json.dumps(dict(wall_s=source["wall_s"], outcomes=failures)) + "\n")
    made = source.get("made") or {}
    print(
        f"{job.kind} job {job.key}: {len(failures)} failed attempts made elsewhere adopted, "
        f"{len(source['successes'])} successes to run again",
        flush=True,
    )
    return dict(
        attempts=len(failures), wall_s=source["wall_s"], commit=made.get("commit"), environment=made.get("environment")
    )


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

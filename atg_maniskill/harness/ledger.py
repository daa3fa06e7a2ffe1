"""The results ledger: one small JSON record per finished harness job, kept under ``results/ledger/``
and committed, so that a table can be printed, checked and extended on any clone.

A record is ``<ledger>/<kind>/<key>.json``: the job's kind, key, parameters and the keys of its
inputs; what it measured (``result``, and per attempt or per episode ``outcomes``, enough to
recompute every interval and test); and how it was made (``made``: commit, threads, wall time, what
ran beside it). It names inputs by key, never by a path of the machine that made it. Heavy artifacts
(datasets, checkpoints, videos) stay in the cache and are rebuilt from their key when a job needs
them; generation and evaluation are deterministic on one machine, so a rebuilt job that measures
something else than its record is a reproducibility failure (``ReproducibilityError``), and the record
is never overwritten. On another machine (another CPU, or other versions of the simulator's stack:
``environment``) the simulation differs in the last digits, and contact-rich tasks grow that into other
outcomes; such a rebuild is ``RebuiltElsewhereError``. A harness told to accept it keeps the record,
files the rebuild's own record under ``<ledger>/rebuilt/`` (``record_rebuilt``), and every job made
from the rebuilt artifacts names them in its ``made.rebuilt_inputs``.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from atg_maniskill.files import write_text
from atg_maniskill.harness.jobs import Job, JobError, cached_result
from atg_maniskill.inputs import InputError, read_json, require

LEDGER_FORMAT = 1
"""``format`` of every record; a reader refuses another."""
VOLATILE = ("train_s", "wall_s")
"""Result fields that measure the machine, not the job: left out when records are compared."""
ENVIRONMENT_PACKAGES = ("sapien", "mani_skill", "torch", "numpy", "scipy")
"""The packages whose versions decide a simulation's last digits, beside the CPU (``environment``)."""
SIMD_FLAGS = ("avx512f", "avx2", "fma")
"""CPU features that numpy's and PhysX's kernels are chosen by."""
ALIKE_REL = 0.02
"""Two environments' simulations of one job whose every outcome agrees (each attempt's success, reason,
steps and skills, each episode's success) and whose numbers agree within this relative difference are
alike: another CPU's arithmetic, grown through contacts, not another result. Measured: mouse placement's
generation made on AMD EPYC family 25 and rerun on family 26 kept every outcome, its pooled smoothness
within 2e-4 and each demo's within 1.5 % (one demo of 96; the next 0.12 %)."""
REBUILT = "rebuilt"
"""``<ledger>/rebuilt/<kind>/<key>/<environment digest>.json``: what a job measured when rebuilt in
another environment than its record's (``record_rebuilt``); tables read only the records."""
REBUILT_MARK = "rebuilt_elsewhere.json"
"""In a cache entry rebuilt elsewhere: the rebuild's record, so the jobs made from it say so."""


class LedgerError(InputError):
    """A record that is unreadable, malformed, or not the record of the job it is filed under."""


class ReproducibilityError(JobError):
    """The same job measured two different things: a rerun against its record, or two ledgers merged."""


class RebuiltElsewhereError(ReproducibilityError):
    """A rebuilt job measured something else than its record, which was made in another environment
    (or before records named theirs): ``record`` is the rebuild's own record."""

    def __init__(self, message: str, record: dict):
        super().__init__(message)
        self.record = record


def record_path(ledger: Path, job: Job) -> Path:
    return Path(ledger) / job.kind / f"{job.key}.json"


def measured(record: dict) -> dict:
    """What a record says the job measured (result without wall times, and the outcomes): the part two
    runs of one job must agree on."""
    result = {k: v for k, v in record["result"].items() if k not in VOLATILE}
    return dict(result=result, outcomes=record.get("outcomes"))


def differences(a: dict, b: dict) -> list[str]:
    """Where two records of one job disagree on what they measured (empty when they agree)."""
    ma, mb = measured(a), measured(b)
    out = [
        f"result.{k}: {ma['result'].get(k)!r} against {mb['result'].get(k)!r}"
        for k in sorted(set(ma["result"]) | set(mb["result"]))
        if ma["result"].get(k) != mb["result"].get(k)
    ]
    oa, ob = ma["outcomes"] or [], mb["outcomes"] or []
    if len(oa) != len(ob):
        out.append(f"outcomes: {len(oa)} against {len(ob)}")
    else:
        out += [f"outcomes[{i}]: {x} against {y}" for i, (x, y) in enumerate(zip(oa, ob)) if x != y][:5]
    return out


def alike(a: dict, b: dict) -> float | None:
    """When two records of one job, made in different environments, measured the same outcomes and
    numbers within ``ALIKE_REL``: the largest relative difference of their numbers (0 when none). None
    when anything else differs: a success, a step count, a skill, a count, or a number by more."""
    largest = 0.0

    def walk(x: Any, y: Any) -> bool:
        nonlocal largest
        if isinstance(x, float) and isinstance(y, float):
            if x == y:
                return True
            rel = abs(x - y) / max(abs(x), abs(y))
            largest = max(largest, rel)
            return rel <= ALIKE_REL
        if isinstance(x, dict) and isinstance(y, dict):
            return x.keys() == y.keys() and all(walk(x[k], y[k]) for k in x)
        if isinstance(x, list) and isinstance(y, list):
            return len(x) == len(y) and all(walk(u, v) for u, v in zip(x, y))
        return type(x) is type(y) and x == y

    return largest if walk(measured(a), measured(b)) else None


def read_record(path: Path) -> dict:
    """One record, checked: format, fields and types, and that its key is its job's."""
    record = read_json(path, LedgerError)
    require(
        record,
        path,
        {"format": int, "kind": str, "key": str, "params": dict, "needs": list, "result": dict, "made": dict},
        LedgerError,
    )
    if record["format"] != LEDGER_FORMAT:
        raise LedgerError(f"{path}: ledger format {record['format']}, this version reads {LEDGER_FORMAT}")
    if Job.key_of(record["kind"], record["params"], [n.split("/")[-1] for n in record["needs"]]) != record["key"]:
        raise LedgerError(f"{path}: its key does not match its kind, params and inputs (edited by hand?)")
    if path.stem != record["key"] or path.parent.name != record["kind"]:
        raise LedgerError(f"{path}: filed under another job's name (it is {record['kind']}/{record['key']})")
    return record


def find_record(ledger: Path, job: Job) -> dict | None:
    """The job's record, or None when the ledger has none."""
    path = record_path(ledger, job)
    return read_record(path) if path.is_file() else None


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(
            ["git", *args], cwd=Path(__file__).resolve().parent, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


@cache
def checkout_state() -> tuple[str | None, bool | None]:
    """(HEAD, whether tracked files differ from it) of the checkout this package runs from, read once
    per process, when its first job starts (``run_jobs`` asks): the code a process runs is the code it
    loaded, whatever is committed while it runs."""
    status = _git("status", "--porcelain", "--untracked-files=no")
    return _git("rev-parse", "HEAD"), (bool(status) if status is not None else None)


@cache
def environment() -> dict[str, Any]:
    """What decides a simulation's last digits on this machine: the CPU's model and SIMD features, and
    the versions of Python and ``ENVIRONMENT_PACKAGES``."""
    info: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            name, _, value = line.partition(":")
            info.setdefault(name.strip(), value.strip())
    except OSError:
        pass
    flags = set(info.get("flags", "").split())
    cpu = info.get("model name") or platform.processor()
    if "cpu family" in info and "model" in info:
        cpu += f" (family {info['cpu family']}, model {info['model']})"
    versions = {}
    for package in ENVIRONMENT_PACKAGES:
        try:
            versions[package] = metadata.version(package.replace("_", "-"))
        except metadata.PackageNotFoundError:
            versions[package] = None
    return dict(
        cpu=cpu or None, simd=[f for f in SIMD_FLAGS if f in flags], python=platform.python_version(), **versions
    )


def machine(
    wall_s: float, load_before: tuple[float, ...], parallel: int, threads: int | None, resumed_s: float = 0.0
) -> dict[str, Any]:
    """``made``: the commit (and whether the checkout had uncommitted changes), torch's threads in the
    job's process (None where the runner cannot know, a Ray node), the cores, the wall time (this run's
    ``wall_s`` plus the ``resumed_s`` that earlier, interrupted runs spent, which is also kept on its
    own where there was any), how many harness jobs ran at once, the load average before and after
    (what else the machine was doing), and the ``environment``."""
    commit, dirty = checkout_state()
    made = dict(
        commit=commit,
        dirty=dirty,
        threads=threads,
        cpus=os.cpu_count(),
        wall_s=round(wall_s + resumed_s, 1),
        parallel=parallel,
        load_before=[round(x, 2) for x in load_before],
        load_after=[round(x, 2) for x in os.getloadavg()],
        environment=environment(),
    )
    if resumed_s:
        made["resumed_s"] = round(resumed_s, 1)
    return made


def make_record(job: Job, result: dict, outcomes: list[dict] | None, made: dict) -> dict:
    return dict(
        format=LEDGER_FORMAT,
        kind=job.kind,
        key=job.key,
        params=job.params,
        needs=[f"{n.kind}/{n.key}" for n in job.needs],
        result=result,
        outcomes=outcomes,
        made=made,
    )


def dumps(record: dict) -> str:
    """A record as text: indented JSON with sorted keys, and one line per outcome (a diff shows
    which attempts or episodes changed; a 120-attempt generation record takes 19 KB)."""
    outcomes = record.get("outcomes")
    text = json.dumps({**record, "outcomes": "\0"}, indent=1, sort_keys=True)
    rows = (
        "null"
        if outcomes is None
        else "[\n" + ",\n".join("  " + json.dumps(o, sort_keys=True) for o in outcomes) + "\n ]"
    )
    return text.replace('"\\u0000"', rows) + "\n"


def write_record(ledger: Path, record: dict) -> Path:
    """File ``record`` (atomically). A record already there for the same job must measure the same: if
    it does, it is kept as it is (its ``made`` says where it was first measured); if not, nothing is
    written and ``ReproducibilityError`` names the differences (``RebuiltElsewhereError`` when the
    two were made in different environments)."""
    path = Path(ledger) / record["kind"] / f"{record['key']}.json"
    if path.is_file():
        old = read_record(path)
        if diff := differences(old, record):
            where = environment_differences(old["made"], record["made"])
            message = (
                f"{record['kind']} job {record['key']} measured something else than its record {path} "
                f"(made at commit {old['made'].get('commit')}, "
                + (f"in another environment: {'; '.join(where)}" if where else "in this same environment")
                + "): "
                + "; ".join(diff)
            )
            raise RebuiltElsewhereError(message, record) if where else ReproducibilityError(message)
        return path
    write_text(path, dumps(record))
    return path


def environment_differences(first: dict, second: dict) -> list[str]:
    """How the environments two records' ``made`` name differ (empty when they are the same; a record
    made before environments were recorded names none, which differs from any)."""
    a, b = first.get("environment"), second.get("environment")
    if a == b:
        return []
    if a is None or b is None:
        return [f"{'the first' if a is None else 'the second'} record names no environment"]
    return [f"{k}: {a.get(k)} against {b.get(k)}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


def rebuilt_path(ledger: Path, kind: str, key: str, env: dict | None) -> Path:
    """Where the record of ``kind``/``key`` rebuilt in environment ``env`` is filed."""
    digest = hashlib.sha256(json.dumps(env, sort_keys=True).encode()).hexdigest()[:12]
    return Path(ledger) / REBUILT / kind / key / f"{digest}.json"


def record_rebuilt(ledger: Path, record: dict) -> Path:
    """File the record of a job rebuilt in another environment than its own record's, under
    ``REBUILT``, one per environment; one already there must measure the same."""
    path = rebuilt_path(ledger, record["kind"], record["key"], record["made"].get("environment"))
    if path.is_file() and (diff := differences(read_json(path, LedgerError), record)):
        raise ReproducibilityError(f"{path}: rebuilt again in its environment, it measured something else: {diff}")
    write_text(path, dumps(record))
    return path


def record_made_in(ledger: Path, record: dict, env: dict) -> dict | None:
    """What the job of ``record`` measured in environment ``env``: the record itself if it was made
    there, else the rebuild filed for ``env`` (``record_rebuilt``), else None."""
    if record["made"].get("environment") == env:
        return record
    path = rebuilt_path(ledger, record["kind"], record["key"], env)
    return read_json(path, LedgerError) if path.is_file() else None


def all_records(ledger: Path) -> list[Path]:
    return sorted(p for p in Path(ledger).glob("*/*.json") if not p.name.startswith("."))


def read_ledger(ledger: Path) -> dict[str, dict]:
    """Every record, checked, by name (``kind/key``)."""
    return {f"{p.parent.name}/{p.stem}": read_record(p) for p in all_records(ledger)}


def job_of(name: str, records: dict[str, dict]) -> Job:
    """The job a record describes, its inputs rebuilt from their own records."""
    record = records.get(name)
    if record is None:
        raise LedgerError(f"the ledger has no record of {name}, an input of another record")
    job = Job(record["kind"], record["params"], tuple(job_of(n, records) for n in record["needs"]))
    if job.key != record["key"]:
        raise LedgerError(f"{name}: its inputs' records do not rebuild its key")
    return job


def merge(ledger: Path, sources: list[Path]) -> dict[str, list[str]]:
    """Add the records of other ledgers (other machines, a Ray cluster's nodes) to ``ledger``. Returns
    the records added, those already there and equal, and the conflicts: the same job with other
    measurements, which are reported and never written."""
    report: dict[str, list[str]] = dict(added=[], same=[], conflicts=[])
    for source in sources:
        if not Path(source).is_dir():
            raise LedgerError(f"{source}: not a ledger folder")
        for path in all_records(source):
            record = read_record(path)
            name = f"{record['kind']}/{record['key']}"
            existed = (Path(ledger) / record["kind"] / path.name).is_file()
            try:
                write_record(ledger, record)
            except ReproducibilityError as e:
                report["conflicts"].append(f"{name} (from {path}): {e}")
                continue
            report["same" if existed else "added"].append(name)
    return report


def outcomes_from_cache(job: Job, cache: Path, result: dict) -> list[dict] | None:
    """What a finished job measured case by case, from its cache entry: per generation attempt its
    seed, success, failure reason, steps, skills and smoothness (``generate/store.smoothness``, full
    precision); per evaluation episode its seed, success_once, success_at_end and steps."""
    folder = job.folder(cache)
    if job.kind == "generate":
        from atg_maniskill.generate import store

        rows = []
        for o in store.committed_outcomes(folder)[: result["attempts"]]:
            changes = np.asarray(o.get("vel_change_deg_s") or [], dtype=float)
            rows.append(
                dict(
                    index=o["index"],
                    seed=o["seed"],
                    success=bool(o["success"]),
                    reason=o["reason"],
                    steps=o.get("steps"),
                    skills=o.get("skills"),
                    smoothness=store.smoothness(np.asarray(changes, dtype=float))
                    if o["success"] and len(changes)
                    else None,
                    **({} if o.get("held") is None else dict(held=o["held"])),  # with a recorded after-success
                )
            )
        return rows
    if job.kind == "evaluate":
        keep = ("episode", "seed", "success_once", "success_at_end", "steps")
        return [{k: e[k] for k in keep} for e in read_json(folder / "eval.json")["per_episode"]]
    return None


def record_job(job: Job, cache: Path, ledger: Path, made: dict, accept_rebuilt_elsewhere: bool = False) -> Path:
    """The ledger record of a job just finished (or found in the cache), from its cache entry; ``made``
    names the inputs whose cache entries were rebuilt elsewhere. With ``accept_rebuilt_elsewhere``, a
    rebuild that measures something else than its record made in another environment is filed
    (``record_rebuilt``) and marked in its cache entry, instead of stopping the harness; a cache entry
    that differs otherwise is set aside (``set_aside``) before the error is raised."""
    result = cached_result(job, cache)
    if result is None:
        raise JobError(f"{job.kind} job {job.key}: no cache entry to record")
    rebuilt = [f"{n.kind}/{n.key}" for n in job.needs if (n.folder(cache) / REBUILT_MARK).is_file()]
    record = make_record(job, result, outcomes_from_cache(job, cache, result), made)
    if rebuilt:
        record["made"] = {**made, "rebuilt_inputs": rebuilt}
    try:
        return write_record(ledger, record)
    except RebuiltElsewhereError as e:
        if not accept_rebuilt_elsewhere:
            set_aside(job, cache)
            raise
        path = record_rebuilt(ledger, e.record)
        write_text(job.folder(cache) / REBUILT_MARK, dumps(e.record))
        print(f"warning: {e}; its rebuild's record is {path}, and the jobs made from it will say so", file=sys.stderr)
        return path
    except ReproducibilityError:
        set_aside(job, cache)
        raise


def check_cached(job: Job, cache: Path, ledger: Path, accept_rebuilt_elsewhere: bool = False) -> None:
    """Hold a recorded job's cache entry, made on this machine, against its record before a job uses it
    (as ``record_job`` holds a rebuild): a cache entry is trusted only if it measures what its record
    says, or is marked as rebuilt elsewhere."""
    if (job.folder(cache) / REBUILT_MARK).is_file() or not has_record(job, ledger):
        return
    record_job(job, cache, ledger, dict(environment=environment()), accept_rebuilt_elsewhere)


def set_aside(job: Job, cache: Path) -> None:
    """Move a cache entry that measured something else than its record out of the cache's way (to
    ``<key>.differs``, replacing an older one), so no job uses it and the next run rebuilds it."""
    folder = job.folder(cache)
    if folder.is_dir():
        aside = folder.with_name(folder.name + ".differs")
        shutil.rmtree(aside, ignore_errors=True)
        folder.rename(aside)


def recorded(job: Job, ledger: Path) -> dict:
    """The record of a job the harness has run (``run_jobs`` leaves one for every job it plans)."""
    record = find_record(ledger, job)
    if record is None:
        raise LedgerError(f"{record_path(ledger, job)}: no record of this {job.kind} job")
    return record


def job_result(job: Job, ledger: Path) -> dict:
    return recorded(job, ledger)["result"]


def has_record(job: Job, ledger: Path) -> bool:
    return record_path(ledger, job).is_file()


def with_records(jobs: list[Job], ledger: Path) -> list[Job]:
    """The jobs that have a record. A table command runs every job it plans, so there these are all of
    them; a page or a docs table built from the ledger alone (a campaign still running) shows these."""
    return [j for j in jobs if has_record(j, ledger)]


def record_names(jobs: list[Job], ledger: Path) -> list[str]:
    """``kind/key`` of each recorded job among ``jobs`` and of everything they read, inputs first: the
    records a table row stands on."""
    names: list[str] = []

    def visit(job: Job) -> None:
        for need in job.needs:
            visit(need)
        name = f"{job.kind}/{job.key}"
        if name not in names and has_record(job, ledger):
            names.append(name)

    for job in jobs:
        visit(job)
    return names


def success_percent(evals: list[Job], ledger: Path) -> list[float]:
    """success_once (%) of each evaluation job."""
    return [100 * job_result(e, ledger)["success_once"] for e in evals]


def episode_smoothness(gen: Job, ledger: Path) -> list[float]:
    """Smoothness of each successful episode of a generation job, in attempt order."""
    return [o["smoothness"] for o in recorded(gen, ledger)["outcomes"] if o["success"] and o["smoothness"] is not None]


def episode_outcomes(evals: list[Job], ledger: Path, metric: str = "success_once") -> list[list[bool]]:
    """Per evaluation job (one per policy seed), each episode's ``success_once`` (succeeded at some
    step) or ``success_at_end`` (still a success at the episode's last step: the object stayed placed)."""
    return [[bool(o[metric]) for o in recorded(e, ledger)["outcomes"]] for e in evals]


def pooled_percent(outcomes: list[list[bool]]) -> float:
    """Successes over every episode of every seed, in %; nan with none."""
    n = sum(map(len, outcomes))
    return 100 * sum(map(sum, outcomes)) / n if n else float("nan")

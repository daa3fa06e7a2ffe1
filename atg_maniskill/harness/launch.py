"""Running harness jobs in dependency order: in this process, in parallel local processes, or as
Ray tasks on a cluster (through ``process_pool.connect_ray``, the project's one Ray helper). Each
job runs in its own process as ``python -m atg_maniskill.harness.launch CACHE WORKERS JOB_JSON``, so a
simulator crash is one failed job."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from atg_maniskill.harness.config import HarnessConfig
from atg_maniskill.harness.jobs import Job, JobError, cached_result, earlier_work_s, run_job
from atg_maniskill.harness.ledger import check_cached, checkout_state, environment, find_record, machine, record_job
from atg_maniskill.harness.progress import kept_progress, prepare_adoption
from atg_maniskill.process_pool import connect_ray


@dataclass(frozen=True)
class Plan:
    order: list[Job]
    """Every job and input, in dependency order."""
    run: list[Job]
    """The jobs that must run."""
    unrecorded: list[Job]
    """Jobs that will not run, whose cache entry has no record yet (made without the ledger)."""


def plan(jobs: list[Job], cache: Path, ledger: Path, artifacts: bool = False) -> Plan:
    """What running ``jobs`` takes. A job runs when it has no record in the ledger, or when a job that
    runs needs its artifacts and the cache lacks them (with ``artifacts``, the caller reads those of
    ``jobs`` themselves): a recorded job is then rebuilt from its key and its new measurements are
    held against its record."""
    order: list[Job] = []
    seen: set[str] = set()

    def visit(job: Job) -> None:
        for need in job.needs:
            visit(need)
        if job.key not in seen:
            seen.add(job.key)
            order.append(job)

    for job in jobs:
        visit(job)
    cached = {j.key for j in order if cached_result(j, cache) is not None}
    recorded = {j.key for j in order if find_record(ledger, j) is not None}
    must: set[str] = set()

    def require(job: Job, artifacts: bool) -> None:
        if job.key in must or job.key in cached or (job.key in recorded and not artifacts):
            return
        must.add(job.key)
        for need in job.needs:
            require(need, artifacts=True)

    for job in jobs:
        require(job, artifacts=artifacts)
    for job in order:
        require(job, artifacts=False)
    return Plan(
        order,
        [j for j in order if j.key in must],
        [j for j in order if j.key in cached and j.key not in recorded and j.key not in must],
    )


def run_jobs(jobs: list[Job], cfg: HarnessConfig, desc: str, artifacts: bool = False) -> None:
    """Run every job the ledger and cache do not hold yet (``plan``; with ``artifacts``, also each of
    ``jobs`` whose cache entry is missing, for a caller that reads it), each after the jobs it needs,
    ``cfg.parallel`` at a time (each in its own process when more than one, or as a Ray task with
    ``cfg.ray_address``), with a jobs-done bar; every finished job gets its ledger record (and a
    cached job without one gets it from its cache entry)."""
    cache, ledger, workers, accept = Path(cfg.cache), cfg.ledger, cfg.workers, cfg.accept_rebuilt_elsewhere
    checkout_state()  # the commit the records will name: this process's, read before any job runs
    todo = plan(jobs, cache, ledger, artifacts)
    for job in todo.order:
        if job not in todo.run and cached_result(job, cache) is not None:
            check_cached(job, cache, ledger, accept)
    todo = plan(jobs, cache, ledger, artifacts)  # an entry set aside or marked is now planned as such
    for job in todo.unrecorded:
        record_job(job, cache, ledger, dict(note="recorded from a cache entry made without the ledger"), accept)
    with tqdm(total=len(todo.order), initial=len(todo.order) - len(todo.run), desc=desc, unit="job") as bar:
        if cfg.parallel <= 1 and cfg.ray_address is None:
            import torch  # the jobs run in this process: their threads are its own

            for job in todo.run:
                bar.set_postfix_str(f"{job.kind} {job.params.get('task', '')}".strip())
                adopted = prepare_adoption(job, cache, ledger, cfg.rebuild_successes_only)
                load, start, earlier = os.getloadavg(), time.perf_counter(), _earlier(job, cache, adopted)
                with kept_progress(job, cache, ledger, where_made(), earlier):
                    run_job(job, cache, workers)
                made = machine(time.perf_counter() - start, load, 1, torch.get_num_threads(), earlier)
                record_job(job, cache, ledger, _with_adopted(made, adopted), accept)
                bar.update()
            return
        parallel = max(cfg.parallel, 1)
        launcher = RayLauncher(cfg.ray_address) if cfg.ray_address else LocalLauncher(parallel)
        _run_launched(todo.run, cache, ledger, workers, parallel, launcher, bar, accept, cfg.rebuild_successes_only)


def where_made() -> dict[str, Any]:
    """What a progress record says of where it was made: the commit and the environment."""
    commit, dirty = checkout_state()
    return dict(commit=commit, dirty=dirty, environment=environment())


def _earlier(job: Job, cache: Path, adopted: dict[str, Any] | None) -> float:
    """The time earlier runs spent on what this one resumes: on this machine, and on attempts adopted."""
    return earlier_work_s(job, cache) + (adopted["wall_s"] if adopted else 0.0)


def _with_adopted(made: dict[str, Any], adopted: dict[str, Any] | None) -> dict[str, Any]:
    """A record's ``made``, naming the attempts it adopted from a progress record made elsewhere."""
    return made if adopted is None else {**made, "adopted": adopted}


def _job_command(cache: Path, workers: int, job: Job) -> list[str]:
    """This interpreter running one job: ``python -m atg_maniskill.harness.launch CACHE WORKERS JOB_JSON``."""
    return [sys.executable, "-m", "atg_maniskill.harness.launch", str(cache), str(workers), json.dumps(job.to_dict())]


class LocalLauncher:
    """Each job in its own local process, its torch threads capped at this machine's share per job.

    Uncapped, every job's torch takes all cores and its OpenMP threads spin waiting for each other:
    two button evaluations at once took 288 s here against 9 s with one thread each."""

    def __init__(self, parallel: int):
        self._env = dict(os.environ, OMP_NUM_THREADS=str(max(1, (os.cpu_count() or 1) // parallel)))

    def threads(self, job: Job) -> int:
        """Torch's threads in the job's process."""
        return int(self._env["OMP_NUM_THREADS"])

    def start(self, job: Job, cache: Path, workers: int, log: Path) -> subprocess.Popen:
        with log.open("w") as f:
            return subprocess.Popen(
                _job_command(cache, workers, job), stdout=f, stderr=subprocess.STDOUT, env=self._env
            )

    def exit_code(self, proc: subprocess.Popen) -> int | None:
        return proc.poll()

    def stop(self, proc: subprocess.Popen) -> None:
        proc.kill()


def _job_process_on_node(cache: Path, workers: int, job: Job, log: Path) -> int:
    """Runs in a Ray worker: the job in its own process there (a simulator crash stays a failed job)."""
    with log.open("w") as f:
        return subprocess.run(_job_command(cache, workers, job), stdout=f, stderr=subprocess.STDOUT).returncode


class RayLauncher:
    """Each job as a Ray task on the cluster at ``address``: a generation or evaluation job reserves
    its workers' CPUs."""

    def __init__(self, address: str):
        self._ray = connect_ray(address)
        self._remote = self._ray.remote(max_retries=0)(_job_process_on_node)

    def threads(self, job: Job) -> None:
        """Torch's threads on the node: its own default, not known here."""
        return None

    def start(self, job: Job, cache: Path, workers: int, log: Path):
        cpus = workers if job.kind in ("generate", "evaluate") else 1
        return self._remote.options(num_cpus=cpus).remote(Path(cache).resolve(), workers, job, log.resolve())

    def exit_code(self, ref) -> int | None:
        ready, _ = self._ray.wait([ref], timeout=0)
        return self._ray.get(ref) if ready else None

    def stop(self, ref) -> None:
        self._ray.cancel(ref, force=True)


def _run_launched(
    todo: list[Job],
    cache: Path,
    ledger: Path,
    workers: int,
    parallel: int,
    launcher,
    bar: tqdm,
    accept: bool,
    successes_only: bool,
) -> None:
    running: dict[str, tuple[Job, Any, Path, tuple[float, ...], float, float]] = {}
    progress: dict[str, tuple[ExitStack, dict | None]] = {}  # each running job's kept progress record
    pending = list(todo)
    try:
        while pending or running:
            for job in [j for j in pending if all(cached_result(n, cache) is not None for n in j.needs)]:
                if len(running) >= parallel:
                    break
                pending.remove(job)
                log = job.folder(cache).with_suffix(".log")  # the job's own output, beside its folder
                log.parent.mkdir(parents=True, exist_ok=True)
                adopted = prepare_adoption(job, cache, ledger, successes_only)
                load, start, earlier = os.getloadavg(), time.perf_counter(), _earlier(job, cache, adopted)
                progress[job.key] = (stack := ExitStack(), adopted)
                stack.enter_context(kept_progress(job, cache, ledger, where_made(), earlier))
                running[job.key] = (job, launcher.start(job, cache, workers, log), log, load, start, earlier)
            if not running:
                raise JobError("jobs left whose inputs can never be ready: " + ", ".join(j.kind for j in pending))
            time.sleep(0.2)
            for key, (job, handle, log, load, start, earlier) in list(running.items()):
                code = launcher.exit_code(handle)
                if code is None:
                    continue
                del running[key]
                stack, adopted = progress.pop(key)
                stack.close()
                if code != 0 or cached_result(job, cache) is None:
                    lines = log.read_text().strip().splitlines() if log.is_file() else []
                    raise JobError(
                        f"{job.kind} job {job.key} failed (exit {code}; log {log}): "
                        f"{lines[-1] if lines else 'no output'}"
                    )
                made = machine(time.perf_counter() - start, load, parallel, launcher.threads(job), earlier)
                record_job(job, cache, ledger, _with_adopted(made, adopted), accept)
                bar.update()
    finally:
        for running_job in running.values():
            launcher.stop(running_job[1])
        for stack, _ in progress.values():
            stack.close()


if __name__ == "__main__":  # one job in its own process: python -m atg_maniskill.harness.launch CACHE WORKERS JOB_JSON
    run_job(Job.from_dict(json.loads(sys.argv[3])), Path(sys.argv[1]), int(sys.argv[2]))

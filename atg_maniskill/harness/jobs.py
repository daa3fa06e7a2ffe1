"""Harness jobs -- skills (source demos + decomposition), expert (re-targeted expert demos), generate,
train, evaluate -- each cached under a content hash of its inputs.

A job's folder is ``<cache>/<kind>/<key>/``; ``job.json`` (its inputs and result) is written last,
atomically, so an interrupted harness run recomputes only the jobs without one. The key hashes the
job's parameters and the keys of the jobs it reads from, so changing anything upstream (a seed, a
demo count, a preset) gives new keys downstream and nothing stale is reused.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import pandas as pd
from tqdm import tqdm

from atg_maniskill.envs.spec import SpecError, task_names
from atg_maniskill.generate.selection import DEFAULT_MANIP_PENALTY
from atg_maniskill.inputs import InputError, read_json, require

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Job:
    kind: str  # skills | expert | generate | train | evaluate
    params: dict[str, Any]
    needs: tuple[Job, ...] = field(default=())

    @property
    def key(self) -> str:
        blob = json.dumps(dict(kind=self.kind, params=self.params, needs=[j.key for j in self.needs]), sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def folder(self, cache: Path) -> Path:
        return Path(cache) / self.kind / self.key

    def to_dict(self) -> dict:
        return dict(kind=self.kind, params=self.params, needs=[j.to_dict() for j in self.needs])

    @classmethod
    def from_dict(cls, d: dict) -> Job:
        return cls(d["kind"], d["params"], tuple(cls.from_dict(n) for n in d["needs"]))


class JobError(RuntimeError):
    """A harness job failed; the message names it and ends with its last error line."""


OUTPUTS = {
    "skills": ("skills/library.json", "skills/source_demos.npz", "source/trajectory.h5"),
    "expert": ("trajectory.h5", "trajectory.json"),
    "generate": ("trajectory.h5", "trajectory.json", "stats.json"),
    "train": ("policy.safetensors", "config.json"),
    "evaluate": ("eval.json",),
}
"""The files each kind of job leaves: a cache entry without them is not a result."""

TRAIN_RESULT = ("episodes", "loss_last", "train_s")
"""The training summary's fields a train job's result keeps."""


def cached_result(job: Job, cache: Path) -> dict | None:
    """The job's committed result, or None. An entry that is damaged (unreadable ``job.json``, another
    job's, or outputs missing) is never trusted: it is named in a warning and the job runs again."""
    folder = job.folder(cache)
    path = folder / "job.json"
    if not path.is_file():
        return None
    try:
        entry = read_json(path)
        require(entry, path, {"kind": str, "params": dict, "result": dict})
        if entry["kind"] != job.kind or entry["params"] != job.params:
            raise InputError(f"{path}: the entry of another job")
        missing = [name for name in OUTPUTS.get(job.kind, ()) if not (folder / name).is_file()]
        if missing:
            raise InputError(f"{path}: its job's output {', '.join(missing)} is missing")
    except InputError as e:
        log.warning("warning: damaged cache entry, recomputed: %s", e)
        os.replace(path, folder / f"job.json.damaged.{time.time_ns()}")
        return None
    return entry["result"]


def run_job(job: Job, cache: Path, workers: int = 1) -> dict:
    """Run one job (its inputs already done) and commit its result; returns the result."""
    out = job.folder(cache)
    out.mkdir(parents=True, exist_ok=True)
    p = job.params
    if job.kind == "skills":
        from atg_maniskill.decompose.pipeline import decompose
        from atg_maniskill.demos.collect import collect_source
        from atg_maniskill.envs.spec import load_spec

        collect_source(p["task"], out / "source")
        result = {
            k: v
            for k, v in decompose(load_spec(p["task"]), out / "source", out / "skills").items()
            if k in ("backend", "demos", "skills")
        }
    elif job.kind == "expert":
        from atg_maniskill.demos.collect import collect_retargeted

        episodes, failures = collect_retargeted(p["task"], p["num"], p["seed"], out, progress=False)
        result = dict(successes=len(episodes), failures=failures)
    elif job.kind == "generate":
        from atg_maniskill.generate.runner import GenerateConfig, generate

        stats = generate(
            GenerateConfig(
                p["task"],
                num=p["num"],
                strategy=p["strategy"],
                seed=p["seed"],
                lambda_manip=p["lambda_manip"],
                lambda_prox=p["lambda_prox"],
                manip_penalty=p.get("manip_penalty", "printed"),
                max_attempts=p.get("max_attempts"),
                method=p.get("method", "autotrialgen"),
                **p.get("settings", {}),
                workers=workers,
                skills=job.needs[0].folder(cache) / "skills",
                out=out,
                progress=False,
            )
        )
        result = {k: stats[k] for k in ("attempts", "successes", "success_rate", "smoothness_deg_s", "failures")}
    elif job.kind == "train":
        from atg_maniskill.policy.train import TrainConfig, train

        summary = train(
            TrainConfig(
                job.needs[0].folder(cache),
                out,
                preset=p["preset"],
                demos=p["demos"],
                seed=p["seed"],
                iters=p.get("iters"),
                progress=False,
            )
        )
        result = {k: summary[k] for k in TRAIN_RESULT}
    elif job.kind == "evaluate":
        from atg_maniskill.policy.rollout import EvaluateConfig, evaluate

        report = evaluate(
            EvaluateConfig(
                job.needs[0].folder(cache),
                episodes=p["episodes"],
                seed=p["seed"],
                obs_noise_m=p.get("obs_noise_m", 0.0),
                obs_noise_deg=p.get("obs_noise_deg", 0.0),
                dynamics=p.get("dynamics", "nominal"),
                workers=workers,
                out=out / "eval.json",
                progress=False,
            )
        )
        result = {k: report[k] for k in ("success_once", "success_at_end", "episodes", "crashed")}
    else:
        raise ValueError(f"unknown job kind {job.kind!r}")
    commit_result(job, cache, result)
    return result


def commit_result(job: Job, cache: Path, result: dict) -> None:
    """Mark the job's folder as its result (``job.json``, written atomically and last)."""
    out = job.folder(cache)
    tmp = out / ".job.json.tmp"
    tmp.write_text(json.dumps(dict(kind=job.kind, params=job.params, result=result), indent=1) + "\n")
    os.replace(tmp, out / "job.json")


def train_job(dataset: Job, preset: str, demos: int, seed: int, iters: int | None = None) -> Job:
    """Training the ``preset`` policy on the first ``demos`` episodes of ``dataset``; ``iters``
    overrides the preset's iteration count and is in the params only when set, so the harness's
    trainings keep their keys."""
    params = dict(preset=preset, demos=demos, seed=seed)
    if iters is not None:
        params["iters"] = iters
    return Job("train", params, (dataset,))


@dataclass(frozen=True)
class HarnessPreset:
    demos: int
    """Generated demos per task and method."""
    policy: str
    """Policy preset (see docs/policy.md)."""
    seeds: tuple[int, ...]
    episodes: int


PRESETS = {
    "smoke": HarnessPreset(demos=10, policy="smoke", seeds=(0,), episodes=4),
    "cpu": HarnessPreset(demos=100, policy="cpu", seeds=(0, 1, 2), episodes=20),
    "paper": HarnessPreset(demos=500, policy="paper", seeds=(0, 1, 2), episodes=50),
}


@dataclass
class HarnessConfig:
    """The settings every table and figure shares; each adds its own fields."""

    preset: Literal["smoke", "cpu", "paper"] = "smoke"
    """smoke: minutes (CI); cpu: one 2-core machine, hours to days (docs/reproducing.md); paper: the
    paper's scale (GPU / cluster)."""
    tasks: list[str] = field(default_factory=task_names)
    """Task variants to run (default: all eight)."""
    seeds: list[int] | None = None
    """Policy seeds (default: the preset's)."""
    episodes: int | None = None
    """Evaluation episodes per seed (default: the preset's)."""
    workers: int = 2
    """Worker processes inside each generation and each evaluation job."""
    parallel: int = 1
    """Jobs run at once, each in its own process (or Ray task)."""
    ray_address: str | None = None
    """Run the jobs as Ray tasks on the cluster at this address; every node must see the cache folder."""
    cache: Path = Path("results/cache")
    """Job cache (content-hashed; safe to keep between runs)."""
    out: Path = Path("results")
    """Where the tables (csv, md) and plots go."""

    def settings(self) -> tuple[HarnessPreset, list[int], int]:
        """The preset, the policy seeds and the episodes per seed (this config's own, else the preset's)."""
        check_tasks(self.tasks)
        preset = PRESETS[self.preset]
        return preset, list(self.seeds or preset.seeds), self.episodes or preset.episodes


def success_percent(evals: list[Job], cache: Path) -> list[float]:
    """success_once (%) of each finished evaluation job."""
    return [100 * cached_result(e, cache)["success_once"] for e in evals]


def with_averaged_row(table: pd.DataFrame, per_task_only: tuple[str, ...] = ()) -> pd.DataFrame:
    """The table with one "averaged" row per method appended; the ``per_task_only`` columns
    (intervals, p-values: meaningless as means) are left empty there."""
    averaged = table.groupby("method", sort=False).mean(numeric_only=True).reset_index().assign(task="averaged")
    for column in per_task_only:
        averaged[column] = float("nan")
    return pd.concat([table, averaged[table.columns]], ignore_index=True)


def episode_smoothness(gen: Job, cache: Path) -> list[float]:
    """Smoothness (``generate/store.smoothness``) of each successful episode of a finished generation job,
    from its attempts (stats.json written before per-episode smoothness existed lacks it)."""
    from atg_maniskill.generate import store

    return store.episode_smoothness(
        store.committed_outcomes(gen.folder(cache))[: cached_result(gen, cache)["attempts"]]
    )


def episode_outcomes(evals: list[Job], cache: Path) -> list[list[bool]]:
    """Per evaluation job (one per policy seed), each episode's ``success_once``."""
    return [[bool(e["success_once"]) for e in read_json(e.folder(cache) / "eval.json")["per_episode"]] for e in evals]


def save_figure(fig, path: Path) -> None:
    """Write a matplotlib figure atomically and close it."""
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=120)
    import matplotlib.pyplot as plt

    plt.close(fig)
    tmp.replace(path)


def check_tasks(tasks: list[str]) -> None:
    unknown = sorted(set(tasks) - set(task_names()))
    if unknown:
        raise SpecError(f"unknown task(s) {', '.join(unknown)}; known tasks: {', '.join(task_names())}")


def generation_job(
    task: str,
    strategy: str,
    num: int,
    lambda_manip: float = 1.0,
    lambda_prox: float = 1.0,
    manip_penalty: str = DEFAULT_MANIP_PENALTY,
    max_attempts: int | None = None,
    method: str = "autotrialgen",
    settings: dict[str, Any] | None = None,
) -> Job:
    """``num`` generated successes (seed 0) from the task's source demos and synth decomposition, in
    at most ``max_attempts`` attempts (default: generate's), with the ``method``'s settings
    (``generate/methods.py``), ``strategy`` and any other ``settings`` (``GenerateConfig`` fields) in
    their place.

    The params name the reading of eq. 1 only when it is not ``printed`` (the reading of every job
    cached before the setting existed), and the attempt cap, the method and other settings only when
    set, so those jobs keep their keys."""
    params = dict(task=task, strategy=strategy, num=num, seed=0, lambda_manip=lambda_manip, lambda_prox=lambda_prox)
    if manip_penalty != "printed":
        params["manip_penalty"] = manip_penalty
    if max_attempts is not None:
        params["max_attempts"] = max_attempts
    if method != "autotrialgen":
        params["method"] = method
    if settings:
        params["settings"] = dict(settings)
    return Job("generate", params, (Job("skills", dict(task=task)),))


def policy_jobs(
    dataset: Job, preset: HarnessPreset, seeds: list[int], episodes: int, demos: int | None = None, **conditions: Any
) -> list[Job]:
    """One evaluation (after its training on the first ``demos`` episodes, default the preset's) per
    policy seed; ``conditions`` (obs_noise_m, obs_noise_deg, dynamics) evaluate in another twin."""
    evals = []
    for seed in seeds:
        training = train_job(dataset, preset.policy, demos or preset.demos, seed)
        evals.append(Job("evaluate", dict(episodes=episodes, seed=seed, **conditions), (training,)))
    return evals


def run_jobs(jobs: list[Job], cfg: HarnessConfig, desc: str) -> None:
    """Run every job not cached yet, each after the jobs it needs, ``cfg.parallel`` at a time (each in
    its own process when more than one, or as a Ray task with ``cfg.ray_address``), with a jobs-done bar."""
    cache, workers = Path(cfg.cache), cfg.workers
    order, seen = [], set()

    def visit(job: Job) -> None:
        for need in job.needs:
            visit(need)
        if job.key not in seen:
            seen.add(job.key)
            order.append(job)

    for job in jobs:
        visit(job)
    todo = [j for j in order if cached_result(j, cache) is None]
    with tqdm(total=len(order), initial=len(order) - len(todo), desc=desc, unit="job") as bar:
        if cfg.parallel <= 1 and cfg.ray_address is None:
            for job in todo:
                bar.set_postfix_str(f"{job.kind} {job.params.get('task', '')}".strip())
                run_job(job, cache, workers)
                bar.update()
            return
        parallel = max(cfg.parallel, 1)
        launcher = RayLauncher(cfg.ray_address) if cfg.ray_address else LocalLauncher(parallel)
        _run_launched(todo, cache, workers, parallel, launcher, bar)


def _job_command(cache: Path, workers: int, job: Job) -> list[str]:
    """This interpreter running one job: ``python -m atg_maniskill.harness.jobs CACHE WORKERS JOB_JSON``."""
    return [sys.executable, "-m", "atg_maniskill.harness.jobs", str(cache), str(workers), json.dumps(job.to_dict())]


class LocalLauncher:
    """Each job in its own local process, its torch threads capped at this machine's share per job.

    Uncapped, every job's torch takes all cores and its OpenMP threads spin waiting for each other:
    two button evaluations at once took 288 s here against 9 s with one thread each."""

    def __init__(self, parallel: int):
        self._env = dict(os.environ, OMP_NUM_THREADS=str(max(1, (os.cpu_count() or 1) // parallel)))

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
        from atg_maniskill.generate.workers import connect_ray

        self._ray = connect_ray(address)
        self._remote = self._ray.remote(max_retries=0)(_job_process_on_node)

    def start(self, job: Job, cache: Path, workers: int, log: Path):
        cpus = workers if job.kind in ("generate", "evaluate") else 1
        return self._remote.options(num_cpus=cpus).remote(Path(cache).resolve(), workers, job, log.resolve())

    def exit_code(self, ref) -> int | None:
        ready, _ = self._ray.wait([ref], timeout=0)
        return self._ray.get(ref) if ready else None

    def stop(self, ref) -> None:
        self._ray.cancel(ref, force=True)


def _run_launched(todo: list[Job], cache: Path, workers: int, parallel: int, launcher, bar: tqdm) -> None:
    running: dict[str, tuple[Job, Any, Path]] = {}
    pending = list(todo)
    try:
        while pending or running:
            for job in [j for j in pending if all(cached_result(n, cache) is not None for n in j.needs)]:
                if len(running) >= parallel:
                    break
                pending.remove(job)
                log = job.folder(cache).with_suffix(".log")  # the job's own output, beside its folder
                log.parent.mkdir(parents=True, exist_ok=True)
                running[job.key] = (job, launcher.start(job, cache, workers, log), log)
            if not running:
                raise JobError("jobs left whose inputs can never be ready: " + ", ".join(j.kind for j in pending))
            time.sleep(0.2)
            for key, (job, handle, log) in list(running.items()):
                code = launcher.exit_code(handle)
                if code is None:
                    continue
                del running[key]
                if code != 0 or cached_result(job, cache) is None:
                    lines = log.read_text().strip().splitlines() if log.is_file() else []
                    raise JobError(
                        f"{job.kind} job {job.key} failed (exit {code}; log {log}): "
                        f"{lines[-1] if lines else 'no output'}"
                    )
                bar.update()
    finally:
        for _, handle, _ in running.values():
            launcher.stop(handle)


def write_tables(table: pd.DataFrame, out: Path, name: str, title: str = "") -> None:
    """``name``.csv and ``name``.md (ours beside the paper's; ``title`` heads the markdown), atomically.
    The markdown rounds to one decimal, p-values (``p_*`` columns) to three significant digits."""
    out.mkdir(parents=True, exist_ok=True)
    shown = table.round({c: 1 for c in table.columns if not c.startswith("p_")})  # p-values keep 3 digits
    shown = shown.assign(**{c: table[c].map(lambda v: f"{v:.3g}") for c in table.columns if c.startswith("p_")})
    markdown = (f"{title}\n\n" if title else "") + shown.to_markdown(index=False) + "\n"
    for suffix, text in ((".csv", table.to_csv(index=False)), (".md", markdown)):
        tmp = out / f".{name}{suffix}.tmp"
        tmp.write_text(text)
        os.replace(tmp, out / f"{name}{suffix}")


if __name__ == "__main__":  # one job in its own process: python -m atg_maniskill.harness.jobs CACHE WORKERS JOB_JSON
    run_job(Job.from_dict(json.loads(sys.argv[3])), Path(sys.argv[1]), int(sys.argv[2]))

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
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
from tqdm import tqdm

from atg_maniskill.envs.spec import task_names


@dataclass(frozen=True)
class Job:
    kind: str  # skills | expert | generate | train | evaluate
    params: dict[str, Any]
    needs: tuple["Job", ...] = field(default=())

    @property
    def key(self) -> str:
        blob = json.dumps(dict(kind=self.kind, params=self.params, needs=[j.key for j in self.needs]), sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def folder(self, cache: Path) -> Path:
        return Path(cache) / self.kind / self.key

    def to_dict(self) -> dict:
        return dict(kind=self.kind, params=self.params, needs=[j.to_dict() for j in self.needs])

    @classmethod
    def from_dict(cls, d: dict) -> "Job":
        return cls(d["kind"], d["params"], tuple(cls.from_dict(n) for n in d["needs"]))


class JobError(RuntimeError):
    """A harness job failed; the message names it and ends with its last error line."""


def cached_result(job: Job, cache: Path) -> dict | None:
    path = job.folder(cache) / "job.json"
    return json.loads(path.read_text())["result"] if path.is_file() else None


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
        result = {k: v for k, v in decompose(load_spec(p["task"]), out / "source", out / "skills").items()
                  if k in ("backend", "demos", "skills")}
    elif job.kind == "expert":
        from atg_maniskill.demos.collect import collect_retargeted

        episodes, failures = collect_retargeted(p["task"], p["num"], p["seed"], out, progress=False)
        result = dict(successes=len(episodes), failures=failures)
    elif job.kind == "generate":
        from atg_maniskill.generate.runner import GenerateConfig, generate

        stats = generate(GenerateConfig(p["task"], num=p["num"], strategy=p["strategy"], seed=p["seed"],
                                        lambda_manip=p["lambda_manip"], lambda_prox=p["lambda_prox"],
                                        workers=workers, skills=job.needs[0].folder(cache) / "skills", out=out,
                                        progress=False))
        result = {k: stats[k] for k in ("attempts", "successes", "success_rate", "smoothness_deg_s", "failures")}
    elif job.kind == "train":
        from atg_maniskill.policy.train import TrainConfig, train

        summary = train(TrainConfig(job.needs[0].folder(cache), out, preset=p["preset"], demos=p["demos"],
                                    seed=p["seed"], progress=False))
        result = {k: summary[k] for k in ("episodes", "loss_last", "train_s")}
    elif job.kind == "evaluate":
        from atg_maniskill.policy.rollout import EvaluateConfig, evaluate

        report = evaluate(EvaluateConfig(job.needs[0].folder(cache), episodes=p["episodes"], seed=p["seed"],
                                         obs_noise_m=p.get("obs_noise_m", 0.0), obs_noise_deg=p.get("obs_noise_deg", 0.0),
                                         dynamics=p.get("dynamics", "nominal"), out=out / "eval.json", progress=False))
        result = {k: report[k] for k in ("success_once", "success_at_end", "episodes")}
    else:
        raise ValueError(f"unknown job kind {job.kind!r}")
    tmp = out / ".job.json.tmp"
    tmp.write_text(json.dumps(dict(kind=job.kind, params=p, result=result), indent=1) + "\n")
    os.replace(tmp, out / "job.json")
    return result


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


def preset_settings(cfg) -> tuple[HarnessPreset, list[int], int]:
    """A table config's preset, policy seeds and episodes per seed (its own, else the preset's)."""
    preset = PRESETS[cfg.preset]
    return preset, list(cfg.seeds or preset.seeds), cfg.episodes or preset.episodes


def success_percent(evals: list[Job], cache: Path) -> list[float]:
    """success_once (%) of each finished evaluation job."""
    return [100 * cached_result(e, cache)["success_once"] for e in evals]


def with_averaged_row(table: pd.DataFrame) -> pd.DataFrame:
    """The table with one "averaged" row per method appended."""
    averaged = table.groupby("method", sort=False).mean(numeric_only=True).reset_index().assign(task="averaged")
    return pd.concat([table, averaged[table.columns]], ignore_index=True)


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
        raise ValueError(f"unknown task(s) {', '.join(unknown)}; known tasks: {', '.join(task_names())}")


def generation_job(task: str, strategy: str, num: int, lambda_manip: float = 1.0, lambda_prox: float = 1.0) -> Job:
    """``num`` generated successes (seed 0) from the task's source demos and synth decomposition."""
    return Job("generate", dict(task=task, strategy=strategy, num=num, seed=0, lambda_manip=lambda_manip,
                                lambda_prox=lambda_prox), (Job("skills", dict(task=task)),))


def policy_jobs(dataset: Job, preset: HarnessPreset, seeds: list[int], episodes: int, demos: int | None = None,
                **conditions: Any) -> list[Job]:
    """One evaluation (after its training on the first ``demos`` episodes, default the preset's) per
    policy seed; ``conditions`` (obs_noise_m, obs_noise_deg, dynamics) evaluate in another twin."""
    evals = []
    for seed in seeds:
        train = Job("train", dict(preset=preset.policy, demos=demos or preset.demos, seed=seed), (dataset,))
        evals.append(Job("evaluate", dict(episodes=episodes, seed=seed, **conditions), (train,)))
    return evals


def run_jobs(jobs: list[Job], cache: Path, workers: int, desc: str, parallel: int = 1) -> None:
    """Run every job not cached yet, each after the jobs it needs, ``parallel`` at a time (each in
    its own process when more than one), with a jobs-done bar."""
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
        if parallel <= 1:
            for job in todo:
                bar.set_postfix_str(f"{job.kind} {job.params.get('task', '')}".strip())
                run_job(job, cache, workers)
                bar.update()
            return
        _run_in_processes(todo, cache, workers, parallel, bar)


def _run_in_processes(todo: list[Job], cache: Path, workers: int, parallel: int, bar: tqdm) -> None:
    running: dict[str, tuple[Job, subprocess.Popen, Path]] = {}
    pending = list(todo)
    try:
        while pending or running:
            for job in [j for j in pending if all(cached_result(n, cache) is not None for n in j.needs)]:
                if len(running) >= parallel:
                    break
                pending.remove(job)
                cmd = [sys.executable, "-m", "atg_maniskill.harness.jobs", str(cache), str(workers),
                       json.dumps(job.to_dict())]
                log = job.folder(cache).with_suffix(".log")  # the job's own output, beside its folder
                log.parent.mkdir(parents=True, exist_ok=True)
                with log.open("w") as f:
                    running[job.key] = (job, subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT), log)
            if not running:
                raise JobError("jobs left whose inputs can never be ready: " + ", ".join(j.kind for j in pending))
            time.sleep(0.2)
            for key, (job, proc, log) in list(running.items()):
                if proc.poll() is None:
                    continue
                del running[key]
                if proc.returncode != 0 or cached_result(job, cache) is None:
                    lines = log.read_text().strip().splitlines()
                    raise JobError(f"{job.kind} job {job.key} failed (exit {proc.returncode}; log {log}): "
                                   f"{lines[-1] if lines else 'no output'}")
                bar.update()
    finally:
        for _, proc, _ in running.values():
            proc.kill()


def write_tables(table: pd.DataFrame, out: Path, name: str, title: str = "") -> None:
    """``name``.csv and ``name``.md (ours beside the paper's; ``title`` heads the markdown), atomically."""
    out.mkdir(parents=True, exist_ok=True)
    markdown = (f"{title}\n\n" if title else "") + table.round(1).to_markdown(index=False) + "\n"
    for suffix, text in ((".csv", table.to_csv(index=False)), (".md", markdown)):
        tmp = out / f".{name}{suffix}.tmp"
        tmp.write_text(text)
        os.replace(tmp, out / f"{name}{suffix}")


if __name__ == "__main__":  # one job in its own process: python -m atg_maniskill.harness.jobs CACHE WORKERS JOB_JSON
    run_job(Job.from_dict(json.loads(sys.argv[3])), Path(sys.argv[1]), int(sys.argv[2]))

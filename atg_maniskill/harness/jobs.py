"""Harness jobs -- skills (source demos + decomposition), generate, train, evaluate -- each cached under a content hash of its inputs.

A job's folder is ``<cache>/<kind>/<key>/``; ``job.json`` (its inputs and result) is written last,
atomically, so an interrupted harness run recomputes only the jobs without one. The key hashes the
job's parameters and the keys of the jobs it reads from, so changing anything upstream (a seed, a
demo count, a preset) gives new keys downstream and nothing stale is reused.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Job:
    kind: str  # skills | generate | train | evaluate
    params: dict[str, Any]
    needs: tuple["Job", ...] = field(default=())

    @property
    def key(self) -> str:
        blob = json.dumps(dict(kind=self.kind, params=self.params, needs=[j.key for j in self.needs]), sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def folder(self, cache: Path) -> Path:
        return Path(cache) / self.kind / self.key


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
                                         out=out / "eval.json", progress=False))
        result = {k: report[k] for k in ("success_once", "success_at_end", "episodes")}
    else:
        raise ValueError(f"unknown job kind {job.kind!r}")
    tmp = out / ".job.json.tmp"
    tmp.write_text(json.dumps(dict(kind=job.kind, params=p, result=result), indent=1) + "\n")
    os.replace(tmp, out / "job.json")
    return result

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
import shutil
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from atg_maniskill.files import locked, write_json
from atg_maniskill.generate.config import DEFAULT_MANIP_PENALTY
from atg_maniskill.harness.config import HarnessPreset
from atg_maniskill.inputs import InputError, read_json, require
from atg_maniskill.policy.config import recipe

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Job:
    kind: str  # skills | expert | generate | train | evaluate
    params: dict[str, Any]
    needs: tuple[Job, ...] = field(default=())

    def __post_init__(self) -> None:
        # params as JSON gives them back (tuples as lists), so that a job equals its cache entry's record
        object.__setattr__(self, "params", json.loads(json.dumps(self.params)))

    @property
    def key(self) -> str:
        return Job.key_of(self.kind, self.params, [j.key for j in self.needs])

    @staticmethod
    def key_of(kind: str, params: dict[str, Any], need_keys: list[str]) -> str:
        """The content hash naming a job: its kind, parameters and its inputs' keys."""
        blob = json.dumps(dict(kind=kind, params=params, needs=need_keys), sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    @property
    def task(self) -> str:
        """The task the job is for: its own, or the first input's that names one (a training's dataset)."""
        return self.params["task"] if "task" in self.params else self.needs[0].task

    def folder(self, cache: Path) -> Path:
        return Path(cache) / self.kind / self.key

    def to_dict(self) -> dict:
        return dict(kind=self.kind, params=self.params, needs=[j.to_dict() for j in self.needs])

    @classmethod
    def from_dict(cls, d: dict) -> Job:
        return cls(d["kind"], d["params"], tuple(cls.from_dict(n) for n in d["needs"]))


def cell_jobs(value: tuple[Job, list[Job]] | list[Job]) -> tuple[Job | None, list[Job]]:
    """A plan cell's (generation job or None, evaluations): Table I's, the ablation's and Table III's cells
    hold their dataset beside their evaluations, Table II's and Fig. 5's the evaluations only."""
    return value if isinstance(value, tuple) else (None, value)


def plan_jobs(plan: dict) -> list[Job]:
    """Every job a table's plan (cell -> its jobs) names, each cell's dataset before its evaluations."""
    out = []
    for value in plan.values():
        gen, evals = cell_jobs(value)
        out += [gen] if gen is not None else []
        out += evals
    return out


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


def adoption_path(job: Job, cache: Path) -> Path:
    """``<cache>/generate/<key>.adopt.json``, beside the job's folder: the failed attempts made elsewhere
    that its generation adopts (``GenerateConfig.adopt``), written by ``progress.prepare_adoption``."""
    return job.folder(cache).with_suffix(".adopt.json")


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


@contextmanager
def building(job: Job, cache: Path) -> Iterator[None]:
    """Hold the job's build lock (``<cache>/<kind>/<key>.lock``): two harness runs or benches on one
    cache that need the same job build it once, the second waiting for the first, instead of writing
    one folder together. Read ``cached_result`` again once it is held."""
    with locked(
        job.folder(cache).with_suffix(".lock"), f"waiting for another process building {job.kind} job {job.key}"
    ):
        yield


def earlier_work_s(job: Job, cache: Path) -> float:
    """Seconds that earlier, interrupted runs of the job spent on work this run resumes from, by the
    job's own clock: a generation's attempting time (``wall_time.json``), a training's time up to its
    saved state. 0 for a job that starts afresh, and for an evaluation, whose episode log keeps no
    times. A record's wall time adds it, so a job resumed across sessions is priced whole."""
    out = job.folder(cache)
    if (out / "job.json").is_file():
        return 0.0
    if job.kind == "generate":
        from atg_maniskill.generate.store import recorded_wall_time

        return recorded_wall_time(out)
    if job.kind == "train":
        from atg_maniskill.policy.training_state import saved_train_s

        return saved_train_s(out)
    return 0.0


def run_job(job: Job, cache: Path, workers: int = 1) -> dict:
    """Run one job (its inputs already done) and commit its result; returns the result. A job another
    process finished meanwhile is not run again (``building``)."""
    with building(job, cache):
        done = cached_result(job, cache)
        return done if done is not None else _build(job, cache, workers)


def _build(job: Job, cache: Path, workers: int) -> dict:
    out = job.folder(cache)
    out.mkdir(parents=True, exist_ok=True)
    p = job.params
    if job.kind == "skills":
        from atg_maniskill.decompose.pipeline import decompose
        from atg_maniskill.demos.collect import collect_source
        from atg_maniskill.envs.spec import load_spec

        collect_source(p["task"], out / "source", style=p.get("style", "scripted"))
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
        from atg_maniskill.generate.config import GenerateConfig
        from atg_maniskill.generate.runner import generate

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
                adopt=adopted if (adopted := adoption_path(job, cache)).is_file() else None,
            )
        )
        result = {k: stats[k] for k in ("attempts", "successes", "success_rate", "smoothness_deg_s", "failures")}
    elif job.kind == "train":
        from atg_maniskill.policy.config import PolicyConfig, TrainConfig
        from atg_maniskill.policy.train import train
        from atg_maniskill.policy.training_state import TrainingRun

        # An interrupted training goes on from its last saved state; one stopped before it saved any
        # has only left logs, which start over with it.
        resume = (out / TrainingRun.STATE).is_file()
        if not resume:
            shutil.rmtree(out)
            out.mkdir()
        summary = train(
            TrainConfig(
                job.needs[0].folder(cache),
                out,
                demos=p["demos"],
                seed=p["seed"],
                resume=resume,
                skills=job.needs[1].folder(cache) / "skills" if len(job.needs) > 1 else None,
                progress=False,
            ),
            PolicyConfig(**p["policy"]),
        )
        result = {k: summary[k] for k in TRAIN_RESULT}
    elif job.kind == "evaluate":
        from atg_maniskill.policy.config import EvaluateConfig
        from atg_maniskill.policy.rollout import evaluate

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
    write_json(job.folder(cache) / "job.json", dict(kind=job.kind, params=job.params, result=result))


POLICY_SETTINGS_ADDED_LATER = {"phase_cue": False, "action_frame": "world"}
"""Policy settings added after the first trainings had keys, with the value those had: a train job's
params name them only when they differ, so adding a setting leaves every key as it was."""


def train_job(dataset: Job, preset: str, demos: int, seed: int, **changes: Any) -> Job:
    """Training the ``preset`` policy, with ``changes`` to its settings (``iters``, a feature flag), on
    the first ``demos`` episodes of ``dataset``. The params hold the whole recipe, not the preset's
    name: a preset whose settings change gives new keys, and equal settings share one training
    whatever they are called (settings added later only where they differ from what trainings had
    before them). A recipe that uses the subtask in progress also needs the task's skills
    job, whose discriminators give it."""
    policy = recipe(preset, **changes)
    needs = (dataset,)
    if policy.uses_phase:  # the phase comes from the task's discriminators
        needs += (dataset.needs[0] if dataset.kind == "generate" else skills_job(dataset.params["task"]),)
    named = {k: v for k, v in asdict(policy).items() if POLICY_SETTINGS_ADDED_LATER.get(k, ...) != v}
    return Job("train", dict(policy=named, demos=demos, seed=seed), needs)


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
    seed: int = 0,
    demo_style: str = "scripted",
) -> Job:
    """``num`` generated successes (attempt i at reset seed ``seed`` + i) from the task's source demos
    (in ``demo_style``) and synth decomposition, in at most ``max_attempts`` attempts (default:
    generate's), with the ``method``'s settings (``generate/methods.py``), ``strategy`` and any other
    ``settings`` (``GenerateConfig`` fields) in their place.

    The params name the reading of eq. 1 only when it is not ``printed`` (the reading of every job
    cached before the setting existed), and the attempt cap, the method and other settings only when
    set, so those jobs keep their keys."""
    params = dict(task=task, strategy=strategy, num=num, seed=seed, lambda_manip=lambda_manip, lambda_prox=lambda_prox)
    if manip_penalty != "printed":
        params["manip_penalty"] = manip_penalty
    if max_attempts is not None:
        params["max_attempts"] = max_attempts
    if method != "autotrialgen":
        params["method"] = method
    if settings:
        params["settings"] = dict(settings)
    return Job("generate", params, (skills_job(task, demo_style),))


def skills_job(task: str, demo_style: str = "scripted") -> Job:
    """The task's source demos in ``demo_style`` (named in the params only when not the default
    scripted one, so the jobs from before the styles keep their keys) and their decomposition."""
    return Job("skills", dict(task=task) if demo_style == "scripted" else dict(task=task, style=demo_style))


def policy_jobs(
    dataset: Job,
    preset: HarnessPreset,
    seeds: list[int],
    episodes: int,
    demos: int | None = None,
    recipe: dict[str, Any] | None = None,
    **conditions: Any,
) -> list[Job]:
    """One evaluation (after its training on the first ``demos`` episodes, default the preset's, with
    the preset's recipe and the ``recipe`` changes over it) per policy seed; ``conditions``
    (obs_noise_m, obs_noise_deg, dynamics) evaluate in another twin."""
    evals = []
    for seed in seeds:
        training = train_job(dataset, preset.policy, demos or preset.demos, seed, **{**preset.recipe, **(recipe or {})})
        evals.append(Job("evaluate", dict(episodes=episodes, seed=seed, **conditions), (training,)))
    return evals

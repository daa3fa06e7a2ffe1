"""`atg table1`: Table I -- policy success (mean +/- std over seeds), generation success and
smoothness for MimicGen's selection (``random``) and ours (``weighted``), beside the paper's numbers.

Per task: one skills job; per method one generation run of ``demos`` successes (seed 0); per
policy seed one training run and one evaluation of ``episodes`` episodes. Jobs run in dependency
order and are cached (``harness/jobs.py``), so a rerun only computes what is missing.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
from tqdm import tqdm

from atg_maniskill.envs.spec import task_names
from atg_maniskill.harness.jobs import Job, cached_result, run_job

METHODS = {"random": "MimicGen", "weighted": "AutoTrialGen"}
REFERENCE = Path(__file__).resolve().parents[1] / "eval_specs" / "paper_reference.csv"
"""The paper's numbers (``eval/`` in the repository, shipped as ``atg_maniskill/eval_specs``)."""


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
class Table1Config:
    """Reproduce Table I: train and evaluate policies on random- and weighted-selection datasets."""

    preset: Literal["smoke", "cpu", "paper"] = "smoke"
    """smoke: minutes (CI); cpu: a 2-core machine overnight; paper: the paper's scale (GPU / cluster)."""
    tasks: list[str] = field(default_factory=task_names)
    """Task variants to run (default: all eight)."""
    seeds: list[int] | None = None
    """Policy seeds (default: the preset's)."""
    episodes: int | None = None
    """Evaluation episodes per seed (default: the preset's)."""
    workers: int = 2
    """Generation workers."""
    cache: Path = Path("results/cache")
    """Job cache (content-hashed; safe to keep between runs)."""
    out: Path = Path("results")
    """Where table1.csv and table1.md go."""


def table1_jobs(cfg: Table1Config) -> dict[tuple[str, str], tuple[Job, list[Job]]]:
    """(task, method) -> (its generation job, its evaluation jobs: one per seed)."""
    preset = PRESETS[cfg.preset]
    unknown = sorted(set(cfg.tasks) - set(task_names()))
    if unknown:
        raise ValueError(f"unknown task(s) {', '.join(unknown)}; known tasks: {', '.join(task_names())}")
    seeds, episodes = cfg.seeds or list(preset.seeds), cfg.episodes or preset.episodes
    plan = {}
    for task in cfg.tasks:
        skills = Job("skills", dict(task=task))
        for method in METHODS:
            gen = Job("generate", dict(task=task, strategy=method, num=preset.demos, seed=0, lambda_manip=1.0,
                                       lambda_prox=1.0), (skills,))
            evals = []
            for seed in seeds:
                train = Job("train", dict(preset=preset.policy, demos=preset.demos, seed=seed), (gen,))
                evals.append(Job("evaluate", dict(episodes=episodes, seed=seed), (train,)))
            plan[(task, method)] = (gen, evals)
    return plan


def _ordered(plan) -> list[Job]:
    """Every job once, each after the jobs it needs."""
    seen, order = set(), []

    def visit(job: Job) -> None:
        for need in job.needs:
            visit(need)
        if job.key not in seen:
            seen.add(job.key)
            order.append(job)

    for gen, evals in plan.values():
        visit(gen)
        for e in evals:
            visit(e)
    return order


def run_table1(cfg: Table1Config) -> pd.DataFrame:
    plan = table1_jobs(cfg)
    jobs = _ordered(plan)
    todo = [j for j in jobs if cached_result(j, cfg.cache) is None]
    with tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc="table1 jobs", unit="job") as bar:
        for job in todo:
            bar.set_postfix_str(f"{job.kind} {job.params.get('task', '')}".strip())
            run_job(job, cfg.cache, cfg.workers)
            bar.update()
    table = table1_frame(plan, cfg.cache)
    write_tables(table, Path(cfg.out), "table1")
    return table


def table1_frame(plan, cache: Path) -> pd.DataFrame:
    ref = pd.read_csv(REFERENCE, comment="#")
    ref = ref[ref.table == "I"].set_index(["task", "method", "metric"])["value"]
    rows = []
    for (task, method), (gen, evals) in plan.items():
        g = cached_result(gen, cache)
        success = [100 * cached_result(e, cache)["success_once"] for e in evals]
        rows.append(dict(task=task, method=METHODS[method], policy_success=np.mean(success),
                         policy_success_std=np.std(success), generation_success=100 * g["success_rate"],
                         smoothness_deg_s=g["smoothness_deg_s"], seeds=len(evals),
                         paper_policy_success=ref.get((task, method, "policy_success"), np.nan),
                         paper_generation_success=ref.get((task, method, "generation_success"), np.nan)))
    table = pd.DataFrame(rows)
    averaged = table.groupby("method", sort=False).mean(numeric_only=True).reset_index().assign(task="averaged")
    return pd.concat([table, averaged[table.columns]], ignore_index=True)


def write_tables(table: pd.DataFrame, out: Path, name: str) -> None:
    """``name``.csv and ``name``.md (ours beside the paper's), each written atomically."""
    out.mkdir(parents=True, exist_ok=True)
    for suffix, text in ((".csv", table.to_csv(index=False)), (".md", table.round(1).to_markdown(index=False) + "\n")):
        tmp = out / f".{name}{suffix}.tmp"
        tmp.write_text(text)
        os.replace(tmp, out / f"{name}{suffix}")

"""`atg table1`: Table I -- policy success (mean +/- std over seeds), generation success and
smoothness for the ``mimicgen`` and ``autotrialgen`` methods (``generate/methods.py``), beside the
paper's numbers.

Per task: one skills job; per method one generation run of ``demos`` successes (seed 0); per
policy seed one training run and one evaluation of ``episodes`` episodes. Jobs run in dependency
order; each leaves a record in the results ledger (``harness/ledger.py``), so a rerun only computes
what is missing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from atg_maniskill.generate.methods import METHODS as PROFILES
from atg_maniskill.harness.config import Table1Config, describe_preset
from atg_maniskill.harness.jobs import Job, generation_job, plan_jobs, policy_jobs
from atg_maniskill.harness.launch import run_jobs
from atg_maniskill.harness.ledger import (
    episode_outcomes,
    episode_smoothness,
    has_record,
    job_result,
    pooled_percent,
    record_names,
    success_percent,
    with_records,
)
from atg_maniskill.report import with_averaged_row, write_tables
from atg_maniskill.stats import bootstrap_difference_p, fisher_p, mean_interval, welch_p, wilson_interval

METHODS = {"mimicgen": "MimicGen", "autotrialgen": "AutoTrialGen"}
"""Our method names (the ``method`` column of ``eval_specs/paper_reference.csv``) -> the paper's."""
REFERENCE = Path(__file__).resolve().parents[1] / "eval_specs" / "paper_reference.csv"
"""The paper's numbers (``eval/`` in the repository, shipped as ``atg_maniskill/eval_specs``)."""


def method_job(task: str, method: str, num: int, data: dict | None = None) -> Job:
    """``num`` successes of a named method with all its own settings (seed 0), but the ``data``
    settings (a preset's data recipe for it, ``HarnessPreset.data``)."""
    return generation_job(task, PROFILES[method].strategy, num, method=method, settings=data)


def table1_jobs(cfg: Table1Config) -> dict[tuple[str, str], tuple[Job, list[Job]]]:
    """(task, method) -> (its generation job, its evaluation jobs: one per seed)."""
    preset, seeds = cfg.settings()
    plan = {}
    for task in cfg.tasks:
        for method in METHODS:
            gen = method_job(task, method, preset.demos, preset.data_for(method, task))
            plan[(task, method)] = (gen, policy_jobs(gen, preset, seeds, cfg.episodes_for(task)))
    return plan


def run_table1(cfg: Table1Config) -> pd.DataFrame:
    plan = table1_jobs(cfg)
    run_jobs(plan_jobs(plan), cfg, "table1 jobs")
    table = table1_frame(plan, cfg.ledger)
    write_tables(table, Path(cfg.out), "table1", describe_preset(cfg.preset))
    return table


PER_TASK_ONLY = (
    "policy_ci95_low",
    "policy_ci95_high",
    "policy_diff_pts",
    "p_policy",
    "generation_ci95_low",
    "generation_ci95_high",
    "generation_diff_pts",
    "p_generation",
    "smoothness_ci95_low",
    "smoothness_ci95_high",
    "smoothness_diff",
    "p_smoothness",
)
"""Intervals and tests: given per task, left empty in the averaged rows."""


def table1_frame(plan, ledger: Path) -> pd.DataFrame:
    """Per task and method: policy success (mean and std over seeds; pooled over every episode with its
    95 % Wilson interval; and pooled ``success_at_end``, the object still placed at the last step),
    generation success with its interval, smoothness per successful episode (mean, 95 % t-interval).
    On the AutoTrialGen row, the differences from MimicGen's with two-sided p-values: a hierarchical
    bootstrap over seeds and episodes for policy success, Fisher's exact test for generation success,
    Welch's t-test for smoothness. From the records there are: a cell without its generation record
    has no row, one without evaluation records no policy numbers."""
    ref = pd.read_csv(REFERENCE, comment="#")
    ref = ref[ref.table == "I"].set_index(["task", "method", "metric"])["value"]
    rows, outcomes, generated, smooth = [], {}, {}, {}
    for (task, method), (gen, evals) in plan.items():
        if not has_record(gen, ledger):
            continue
        evals = with_records(evals, ledger)
        g = job_result(gen, ledger)
        success = success_percent(evals, ledger)
        episodes = outcomes[(task, method)] = episode_outcomes(evals, ledger)
        generated[(task, method)] = (g["successes"], g["attempts"])
        k, n = sum(map(sum, episodes)), sum(map(len, episodes))
        p_low, p_high = wilson_interval(k, n)
        g_low, g_high = wilson_interval(g["successes"], g["attempts"])
        smooth[(task, method)] = episode_smoothness(gen, ledger)
        s_mean, s_low, s_high = mean_interval(smooth[(task, method)])
        row = dict(
            task=task,
            method=METHODS[method],
            policy_success=np.mean(success) if success else np.nan,
            policy_success_std=np.std(success) if success else np.nan,
            seeds=len(evals),
            episodes=n,
            policy_ci95_low=100 * p_low,
            policy_ci95_high=100 * p_high,
            policy_success_at_end=pooled_percent(episode_outcomes(evals, ledger, "success_at_end")),
            generation_success=100 * g["success_rate"],
            attempts=g["attempts"],
            generation_ci95_low=100 * g_low,
            generation_ci95_high=100 * g_high,
            smoothness_deg_s=s_mean,
            smoothness_ci95_low=s_low,
            smoothness_ci95_high=s_high,
            # evaluations cached before crashes were counted carry no "crashed"
            crashed_episodes=sum(job_result(e, ledger).get("crashed", 0) for e in evals),
            paper_policy_success=ref.get((task, method, "policy_success"), np.nan),
            paper_generation_success=ref.get((task, method, "generation_success"), np.nan),
            policy_diff_pts=np.nan,
            p_policy=np.nan,
            generation_diff_pts=np.nan,
            p_generation=np.nan,
            smoothness_diff=np.nan,
            p_smoothness=np.nan,
            records=" ".join(record_names([gen, *evals], ledger)),
        )
        if method == "autotrialgen" and (task, "mimicgen") in outcomes:
            if episodes and outcomes[(task, "mimicgen")]:
                diff, p = bootstrap_difference_p(outcomes[(task, "mimicgen")], episodes)
                row.update(policy_diff_pts=100 * diff, p_policy=p)
            (ka, na), (kb, nb) = generated[(task, "mimicgen")], generated[(task, "autotrialgen")]
            row.update(
                generation_diff_pts=100 * (kb / nb - ka / na),
                p_generation=fisher_p(kb, nb, ka, na),
                smoothness_diff=s_mean - float(np.mean(smooth[(task, "mimicgen")] or [np.nan])),
                p_smoothness=welch_p(smooth[(task, "mimicgen")], smooth[(task, method)]),
            )
        rows.append(row)
    return with_averaged_row(pd.DataFrame(rows), PER_TASK_ONLY)

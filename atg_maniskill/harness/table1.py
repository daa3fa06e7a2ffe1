"""`atg table1`: Table I -- policy success (mean +/- std over seeds), generation success and
smoothness for MimicGen's selection (``random``) and ours (``weighted``), beside the paper's numbers.

Per task: one skills job; per method one generation run of ``demos`` successes (seed 0); per
policy seed one training run and one evaluation of ``episodes`` episodes. Jobs run in dependency
order and are cached (``harness/jobs.py``), so a rerun only computes what is missing.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from atg_maniskill.harness.jobs import (HarnessConfig, Job, cached_result, generation_job, policy_jobs,
                                        run_jobs, success_percent, with_averaged_row, write_tables)

METHODS = {"random": "MimicGen", "weighted": "AutoTrialGen"}
REFERENCE = Path(__file__).resolve().parents[1] / "eval_specs" / "paper_reference.csv"
"""The paper's numbers (``eval/`` in the repository, shipped as ``atg_maniskill/eval_specs``)."""


@dataclass
class Table1Config(HarnessConfig):
    """Reproduce Table I: train and evaluate policies on random- and weighted-selection datasets."""


def table1_jobs(cfg: Table1Config) -> dict[tuple[str, str], tuple[Job, list[Job]]]:
    """(task, method) -> (its generation job, its evaluation jobs: one per seed)."""
    preset, seeds, episodes = cfg.settings()
    plan = {}
    for task in cfg.tasks:
        for method in METHODS:
            gen = generation_job(task, method, preset.demos)
            plan[(task, method)] = (gen, policy_jobs(gen, preset, seeds, episodes))
    return plan


def run_table1(cfg: Table1Config) -> pd.DataFrame:
    plan = table1_jobs(cfg)
    run_jobs([j for gen, evals in plan.values() for j in (gen, *evals)], cfg, "table1 jobs")
    table = table1_frame(plan, cfg.cache)
    write_tables(table, Path(cfg.out), "table1")
    return table


def table1_frame(plan, cache: Path) -> pd.DataFrame:
    ref = pd.read_csv(REFERENCE, comment="#")
    ref = ref[ref.table == "I"].set_index(["task", "method", "metric"])["value"]
    rows = []
    for (task, method), (gen, evals) in plan.items():
        g = cached_result(gen, cache)
        success = success_percent(evals, cache)
        rows.append(dict(task=task, method=METHODS[method], policy_success=np.mean(success),
                         policy_success_std=np.std(success), generation_success=100 * g["success_rate"],
                         smoothness_deg_s=g["smoothness_deg_s"], seeds=len(evals),
                         # evaluations cached before crashes were counted carry no "crashed"
                         crashed_episodes=sum(cached_result(e, cache).get("crashed", 0) for e in evals),
                         paper_policy_success=ref.get((task, method, "policy_success"), np.nan),
                         paper_generation_success=ref.get((task, method, "generation_success"), np.nan)))
    return with_averaged_row(pd.DataFrame(rows))

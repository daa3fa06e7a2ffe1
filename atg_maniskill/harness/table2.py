"""`atg table2`: Table II's *simulation proxy*. We have no real robot, so the same policies as
Table I are evaluated in a held-out twin: object dynamics drawn from outside the training ranges
and object-pose observations perturbed like a pose estimator's (default 5 mm / 2 deg). Its numbers
stand beside the paper's real-robot ones and are labelled as a proxy wherever they appear."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from atg_maniskill.harness.config import Table2Config
from atg_maniskill.harness.jobs import plan_jobs, policy_jobs
from atg_maniskill.harness.launch import run_jobs
from atg_maniskill.harness.ledger import episode_outcomes, pooled_percent, record_names, success_percent, with_records
from atg_maniskill.harness.table1 import METHODS, REFERENCE, method_job
from atg_maniskill.report import with_averaged_row, write_tables


def table2_jobs(cfg: Table2Config) -> dict:
    preset, seeds = cfg.settings()
    return {
        (task, method): policy_jobs(
            method_job(task, method, preset.demos, preset.data_for(method, task)),
            preset,
            seeds,
            cfg.episodes_for(task),
            obs_noise_m=cfg.obs_noise_m,
            obs_noise_deg=cfg.obs_noise_deg,
            dynamics="held_out",
        )
        for task in cfg.tasks
        for method in METHODS
    }


def run_table2(cfg: Table2Config) -> pd.DataFrame:
    plan = table2_jobs(cfg)
    run_jobs(plan_jobs(plan), cfg, "table2 jobs")
    table = table2_frame(plan, cfg.ledger)
    write_tables(
        table,
        Path(cfg.out),
        "table2",
        f"Table II, SIMULATION PROXY (no real robot): held-out dynamics and "
        f"pose noise {cfg.obs_noise_m * 1000:g} mm / {cfg.obs_noise_deg:g} deg; the paper's column is its real UR10.",
    )
    return table


def table2_frame(plan, ledger: Path) -> pd.DataFrame:
    """Per task and method: the proxy's policy success (mean and std over seeds) beside the paper's real
    robot, for the cells with evaluation records."""
    ref = pd.read_csv(REFERENCE, comment="#")
    ref = ref[ref.table == "II"].set_index(["task", "method"])["value"]
    rows = []
    for (task, method), evals in plan.items():
        if not (evals := with_records(evals, ledger)):
            continue
        success = success_percent(evals, ledger)
        rows.append(
            dict(
                task=task,
                method=METHODS[method],
                sim_proxy_success=np.mean(success),
                sim_proxy_success_std=np.std(success),
                sim_proxy_success_at_end=pooled_percent(episode_outcomes(evals, ledger, "success_at_end")),
                paper_real_success=ref.get((task, method), np.nan),
                records=" ".join(record_names(evals, ledger)),
            )
        )
    columns = ["task", "method", "sim_proxy_success", "sim_proxy_success_std", "sim_proxy_success_at_end"]
    columns += ["paper_real_success", "records"]
    return with_averaged_row(pd.DataFrame(rows, columns=columns))

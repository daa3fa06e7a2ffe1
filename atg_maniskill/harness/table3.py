"""`atg table3`: Table III -- the lambda_1 : lambda_2 ablation of weighted selection, in either reading
of eq. 1 (``--manip-penalty``).

Policy success averaged over the short-horizon tasks, the long-horizon tasks and all, for each ratio;
a PNG plots ours beside the paper's. With ``--attempts N``, the generation side only: per task and
ratio, N attempts, their success rate with its Wilson interval and Fisher's p against 1:1, smoothness
and failure reasons, and a PNG of the rates."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from atg_maniskill.envs.spec import load_spec
from atg_maniskill.generate.config import TABLE3_RATIOS
from atg_maniskill.harness.config import Table3Config
from atg_maniskill.harness.jobs import generation_job, plan_jobs, policy_jobs
from atg_maniskill.harness.launch import run_jobs
from atg_maniskill.harness.ledger import has_record, job_result, record_names, success_percent, with_records
from atg_maniskill.harness.table1 import REFERENCE
from atg_maniskill.report import save_figure, write_tables
from atg_maniskill.stats import fisher_p, wilson_interval


def table3_jobs(cfg: Table3Config) -> dict[tuple[str, str], tuple]:
    """(task, "l1:l2") -> (generation job, evaluation jobs; none with ``attempts``)."""
    preset, seeds = cfg.settings()
    if cfg.attempts is not None and cfg.attempts < 1:
        raise ValueError(f"--attempts must be at least 1, got {cfg.attempts}")
    plan = {}
    for task in cfg.tasks:
        for l1, l2 in cfg.ratio_pairs():
            # With one term weighted 0 the argmin is the same in both readings: one job serves both.
            reading = cfg.manip_penalty if l1 and l2 else "printed"
            gen = generation_job(
                task,
                "weighted",
                cfg.attempts or preset.demos,
                float(l1),
                float(l2),
                reading,
                max_attempts=cfg.attempts,
                settings=preset.data_for("autotrialgen", task, cfg.attempts),
            )
            evals = [] if cfg.attempts else policy_jobs(gen, preset, seeds, cfg.episodes_for(task))
            plan[(task, f"{l1}:{l2}")] = (gen, evals)
    return plan


def run_table3(cfg: Table3Config) -> pd.DataFrame:
    plan = table3_jobs(cfg)
    run_jobs(plan_jobs(plan), cfg, "table3 jobs")
    if cfg.attempts:
        table = table3_generation_frame(plan, cfg.ledger)
        title = f"Table III, generation side: {cfg.attempts} attempts per cell, seed 0, eq. 1 {cfg.manip_penalty}"
        write_tables(table, Path(cfg.out), "table3", title)
        plot_table3_generation(table, title, Path(cfg.out) / "table3.png")
        return table
    table = table3_frame(plan, cfg.ledger)
    write_tables(table, Path(cfg.out), "table3", f"Table III, policy success (%), eq. 1 {cfg.manip_penalty}")
    plot_table3(table, Path(cfg.out) / "table3.png")
    return table


def table3_generation_frame(plan, ledger: Path) -> pd.DataFrame:
    """Per task and ratio: generation success (%) with its 95 % Wilson interval, Fisher's two-sided p
    against the task's 1:1 cell (when it ran), smoothness and failures by reason."""
    results = {cell: job_result(gen, ledger) for cell, (gen, _) in plan.items() if has_record(gen, ledger)}
    rows = []
    for (task, ratio), r in results.items():
        low, high = wilson_interval(r["successes"], r["attempts"])
        base = results.get((task, "1:1"))
        rows.append(
            dict(
                task=task,
                ratio=ratio,
                attempts=r["attempts"],
                successes=r["successes"],
                generation_success=100 * r["successes"] / r["attempts"],
                ci95_low=100 * low,
                ci95_high=100 * high,
                p_vs_1_1=np.nan
                if base is None or ratio == "1:1"
                else fisher_p(r["successes"], r["attempts"], base["successes"], base["attempts"]),
                smoothness_deg_s=r["smoothness_deg_s"],
                failures=", ".join(f"{k} {v}" for k, v in r["failures"].items()) or "none",
                records=" ".join(record_names([plan[(task, ratio)][0]], ledger)),
            )
        )
    return pd.DataFrame(rows)


def plot_table3_generation(table: pd.DataFrame, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, (task, rows) in enumerate(table.groupby("task", sort=False)):
        x = np.arange(len(rows)) + (i - table.task.nunique() / 2) * 0.05
        ax.errorbar(
            x,
            rows.generation_success,
            yerr=[rows.generation_success - rows.ci95_low, rows.ci95_high - rows.generation_success],
            fmt="o-",
            capsize=3,
            label=task,
        )
        ax.set_xticks(np.arange(len(rows)), list(rows.ratio))
    ax.set_xlabel("lambda_1 (manipulability) : lambda_2 (pose proximity)")
    ax.set_ylabel("generation success (%), 95 % Wilson interval")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def table3_frame(plan, ledger: Path) -> pd.DataFrame:
    """Rows: short_horizon / long_horizon / all (only groups with tasks); columns: ours and the paper's per
    ratio. From the records there are: a group's mean at a ratio is left empty unless every task of
    the group has evaluation records there."""
    ref = pd.read_csv(REFERENCE, comment="#")
    ref = ref[ref.table == "III"].set_index(["task", "metric"])["value"]
    per_task = pd.DataFrame(
        [
            dict(
                task=task,
                ratio=ratio,
                horizon=load_spec(task).horizon,
                success=np.mean(success_percent(done, ledger)) if (done := with_records(evals, ledger)) else np.nan,
                records=" ".join(record_names([gen, *evals], ledger)),
            )
            for (task, ratio), (gen, evals) in plan.items()
        ],
        columns=["task", "ratio", "horizon", "success", "records"],
    )
    rows = []
    for group, members in (
        ("short_horizon", per_task[per_task.horizon == "short"]),
        ("long_horizon", per_task[per_task.horizon == "long"]),
        ("all", per_task),
    ):
        if len(members):
            means = members.groupby("ratio", sort=False).success.agg(lambda x: x.mean(skipna=False))
            rows.append(
                dict(
                    group=group,
                    tasks=members.task.nunique(),
                    **{r: means[r] for r in means.index},
                    **{f"paper {r}": ref.get((group, f"lambda_{r}"), np.nan) for r in means.index},
                    records=" ".join(dict.fromkeys(" ".join(members.records).split())),
                )
            )
    return pd.DataFrame(rows)


def plot_table3(table: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ratios = [f"{a}:{b}" for a, b in TABLE3_RATIOS if f"{a}:{b}" in table.columns]
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, row in table.iterrows():
        color = f"C{i}"
        ax.plot(ratios, [row[r] for r in ratios], "o-", color=color, label=f"ours, {row.group} ({row.tasks} tasks)")
        ax.plot(ratios, [row[f"paper {r}"] for r in ratios], "s--", color=color, alpha=0.5, label=f"paper, {row.group}")
    ax.set_xlabel("lambda_1 (manipulability) : lambda_2 (pose proximity)")
    ax.set_ylabel("policy success (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)

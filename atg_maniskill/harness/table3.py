"""`atg table3`: Table III -- the lambda_1 : lambda_2 ablation of weighted selection. Policy success
averaged over the short-horizon tasks, the long-horizon tasks and all, for each ratio; a PNG plots
ours beside the paper's."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from atg_maniskill.envs.spec import load_spec
from atg_maniskill.harness.jobs import (HarnessConfig, generation_job, policy_jobs, run_jobs,
                                        save_figure, success_percent, write_tables)
from atg_maniskill.harness.table1 import REFERENCE

RATIOS = ((0, 1), (1, 5), (1, 2), (1, 1), (2, 1), (5, 1), (1, 0))
"""lambda_1 (manipulability) : lambda_2 (pose proximity), the paper's seven."""


@dataclass
class Table3Config(HarnessConfig):
    """Reproduce Table III: weighted selection at seven lambda_1 : lambda_2 ratios."""


def table3_jobs(cfg: Table3Config) -> dict[tuple[str, str], tuple]:
    """(task, "l1:l2") -> (generation job, evaluation jobs)."""
    preset, seeds, episodes = cfg.settings()
    plan = {}
    for task in cfg.tasks:
        for l1, l2 in RATIOS:
            gen = generation_job(task, "weighted", preset.demos, float(l1), float(l2))
            plan[(task, f"{l1}:{l2}")] = (gen, policy_jobs(gen, preset, seeds, episodes))
    return plan


def run_table3(cfg: Table3Config) -> pd.DataFrame:
    plan = table3_jobs(cfg)
    run_jobs([j for gen, evals in plan.values() for j in (gen, *evals)], cfg, "table3 jobs")
    table = table3_frame(plan, cfg.cache)
    write_tables(table, Path(cfg.out), "table3")
    plot_table3(table, Path(cfg.out) / "table3.png")
    return table


def table3_frame(plan, cache: Path) -> pd.DataFrame:
    """Rows: short_horizon / long_horizon / all (only groups with tasks); columns: ours and the paper's per ratio."""
    ref = pd.read_csv(REFERENCE, comment="#")
    ref = ref[ref.table == "III"].set_index(["task", "metric"])["value"]
    per_task = pd.DataFrame([dict(task=task, ratio=ratio, horizon=load_spec(task).horizon,
                                  success=np.mean(success_percent(evals, cache)))
                             for (task, ratio), (_, evals) in plan.items()])
    rows = []
    for group, members in (("short_horizon", per_task[per_task.horizon == "short"]),
                           ("long_horizon", per_task[per_task.horizon == "long"]), ("all", per_task)):
        if len(members):
            means = members.groupby("ratio", sort=False).success.mean()
            rows.append(dict(group=group, tasks=members.task.nunique(), **{r: means[r] for r in means.index},
                             **{f"paper {r}": ref.get((group, f"lambda_{r}"), np.nan) for r in means.index}))
    return pd.DataFrame(rows)


def plot_table3(table: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ratios = [f"{a}:{b}" for a, b in RATIOS]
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

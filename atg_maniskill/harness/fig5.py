"""`atg fig5`: Fig. 5 -- policy success against dataset size (generated demos), and generated vs
expert ("human-collected") datasets of equal size, on button pressing, cup hanging and tea pouring.

A run's first N successes do not depend on how many it was asked for (generation is
deterministic in attempt order), so one generation job of the largest size per task serves every
size: each policy trains on its first N episodes. The expert side does the same with re-targeted
expert demos (our stand-in for teleoperation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from atg_maniskill.harness.jobs import (HarnessConfig, Job, generation_job, policy_jobs, run_jobs,
                                        save_figure, success_percent, write_tables)

FIG5_TASKS = ["button_pressing", "cup_hanging", "tea_pouring"]
SIZES = {"smoke": [5, 10], "cpu": [50, 100], "paper": [50, 100, 500, 1000]}


@dataclass
class Fig5Config(HarnessConfig):
    """Fig. 5: success vs data scale, and generated vs expert data of equal size."""

    tasks: list[str] = field(default_factory=lambda: list(FIG5_TASKS))
    """Task variants to run (default: the paper's three)."""
    sizes: list[int] | None = None
    """Dataset sizes (default: the preset's: smoke 5, 10; cpu 50, 100; paper 50, 100, 500, 1000)."""


def fig5_jobs(cfg: Fig5Config) -> dict[tuple[str, str, int], list[Job]]:
    """(task, source, size) -> evaluation jobs; source is generated (weighted) or expert."""
    preset, seeds, episodes = cfg.settings()
    sizes = sorted(cfg.sizes or SIZES[cfg.preset])
    plan = {}
    for task in cfg.tasks:
        sources = {"generated": generation_job(task, "weighted", sizes[-1]),
                   "expert": Job("expert", dict(task=task, num=sizes[-1], seed=0))}
        for source, dataset in sources.items():
            for n in sizes:
                plan[(task, source, n)] = policy_jobs(dataset, preset, seeds, episodes, demos=n)
    return plan


def run_fig5(cfg: Fig5Config) -> pd.DataFrame:
    plan = fig5_jobs(cfg)
    run_jobs([e for evals in plan.values() for e in evals], cfg, "fig5 jobs")
    rows = []
    for (task, source, n), evals in plan.items():
        success = success_percent(evals, cfg.cache)
        rows.append(dict(task=task, source=source, demos=n, success=np.mean(success), success_std=np.std(success)))
    table = pd.DataFrame(rows)
    write_tables(table, Path(cfg.out), "fig5")
    plot_fig5(table, Path(cfg.out) / "fig5.png")
    return table


def plot_fig5(table: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(table.task))
    fig, axes = plt.subplots(1, len(tasks), figsize=(4 * len(tasks), 3.5), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        for source, style in (("generated", "o-"), ("expert", "s--")):
            rows = table[(table.task == task) & (table.source == source)].sort_values("demos")
            ax.errorbar(rows.demos, rows.success, yerr=rows.success_std, fmt=style, capsize=3,
                        label="AutoTrialGen (generated)" if source == "generated" else "expert demos")
        ax.set_xscale("log")
        sizes = sorted(set(table.demos))
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.minorticks_off()
        ax.set_title(task.replace("_", " "))
        ax.set_xlabel("demonstrations")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("policy success (%)")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)

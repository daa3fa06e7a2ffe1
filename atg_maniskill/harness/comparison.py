"""Policies compared with one baseline variant on the same task (issue 30): the data sources of "what
makes generated data trainable" (``campaign.trainability_plan``: the 2 x 2 ablation's cells and
``autotrialgen`` with MimicGen's action noise, against ``autotrialgen``'s own data), and the levers of
the policy recipe (``campaign.lever_plan``, against the current recipe). Each variant's row sets its
policy success beside the properties of its data that could explain it: the generation success, the
smoothness, and the demo length."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from atg_maniskill.harness.ledger import (
    episode_outcomes,
    episode_smoothness,
    has_record,
    job_result,
    pooled_percent,
    read_record,
    record_names,
    record_path,
    with_records,
)
from atg_maniskill.stats import bootstrap_difference_p, mean_interval, wilson_interval


def _mean_demo_steps(gen, ledger: Path) -> float:
    steps = [o["steps"] for o in read_record(record_path(ledger, gen))["outcomes"] if o["success"]]
    return float(np.mean(steps)) if steps else np.nan


def comparison_frame(plan, ledger: Path, baseline: str) -> pd.DataFrame:
    """Per task and variant (``plan``: (task, variant) -> (generation job, evaluation jobs)): policy
    success pooled over seeds and episodes (Wilson 95 %) and ``success_at_end``; the differences of
    both from the ``baseline`` variant's on the same task with two-sided p-values (hierarchical
    bootstrap over seeds and episodes, 10 000 resamples, so 0 means below 1e-4); and the data's
    generation success, smoothness and mean demo length. From the records there are."""
    rows, outcomes, at_end = [], {}, {}
    for (task, variant), (gen, evals) in plan.items():
        if not has_record(gen, ledger):
            continue
        evals = with_records(evals, ledger)
        episodes = outcomes[(task, variant)] = episode_outcomes(evals, ledger)
        at_end[(task, variant)] = episode_outcomes(evals, ledger, "success_at_end")
        k, n = sum(map(sum, episodes)), sum(map(len, episodes))
        low, high = wilson_interval(k, n) if n else (np.nan, np.nan)
        s_mean, _, _ = mean_interval(episode_smoothness(gen, ledger))
        g = job_result(gen, ledger)
        rows.append(
            dict(
                task=task,
                variant=variant,
                seeds=len(evals),
                episodes=n,
                policy_success=100 * k / n if n else np.nan,
                policy_ci95_low=100 * low,
                policy_ci95_high=100 * high,
                policy_success_at_end=pooled_percent(at_end[(task, variant)]),
                diff_vs_baseline_pts=np.nan,
                p_vs_baseline=np.nan,
                at_end_diff_vs_baseline_pts=np.nan,
                p_at_end_vs_baseline=np.nan,
                generation_success=100 * g["success_rate"],
                smoothness_deg_s=s_mean,
                mean_demo_steps=_mean_demo_steps(gen, ledger),
                records=" ".join(record_names([gen, *evals], ledger)),
            )
        )
    for row in rows:
        key, base_key = (row["task"], row["variant"]), (row["task"], baseline)
        if row["variant"] == baseline or not outcomes.get(base_key) or not outcomes[key]:
            continue
        diff, p = bootstrap_difference_p(outcomes[base_key], outcomes[key])
        row.update(diff_vs_baseline_pts=100 * diff, p_vs_baseline=p)
        diff, p = bootstrap_difference_p(at_end[base_key], at_end[key])
        row.update(at_end_diff_vs_baseline_pts=100 * diff, p_at_end_vs_baseline=p)
    return pd.DataFrame(rows)

"""`atg ablation`: the table the paper does not have -- selection {random, weighted} x pipeline
{MimicGen's, ours}, to tell which part of a gain comes from choosing skills and which from the way
they are bridged and executed.

Selection is MimicGen's (random, one source demo for every subtask) or ours (weighted, eq. 1-5, per
subtask); the pipeline is everything else (segments, transitions, executor, noise, checks) as the
``mimicgen`` or ``autotrialgen`` method has it (``generate/methods.py``). Random x MimicGen's is the
``mimicgen`` method and weighted x ours the ``autotrialgen`` method, so two cells are Table I's methods.

Per task and cell: generation success with its 95 % Wilson interval, smoothness per successful episode
(mean and 95 % t-interval; ``generate/store.smoothness`` says what is measured and on which time base),
failures by reason, and, without ``--attempts``, policy success pooled over seeds and episodes. Each
weighted row carries the selection effect (weighted - random, same pipeline) and each row of our
pipeline the pipeline effect (ours - MimicGen's, same selection), with two-sided p-values: Fisher's
exact test for generation, Welch's t-test for smoothness, the hierarchical bootstrap for policy success.
A PNG holds one smoothness histogram per task and cell.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np
import pandas as pd

from atg_maniskill.generate.methods import METHODS, mixed
from atg_maniskill.harness.config import AblationConfig
from atg_maniskill.harness.jobs import Job, generation_job, plan_jobs, policy_jobs
from atg_maniskill.harness.launch import run_jobs
from atg_maniskill.harness.ledger import (
    episode_outcomes,
    episode_smoothness,
    has_record,
    job_result,
    pooled_percent,
    record_names,
    with_records,
)
from atg_maniskill.report import histogram_grid, write_tables
from atg_maniskill.stats import bootstrap_difference_p, fisher_p, mean_interval, welch_p, wilson_interval

SELECTIONS = {"random": "mimicgen", "weighted": "autotrialgen"}
"""Selection -> the method whose selection settings it is."""
PIPELINES = {"MimicGen's": "mimicgen", "ours": "autotrialgen"}
"""Pipeline -> the method whose other settings it is."""


def ablation_job(
    task: str,
    selection: str,
    pipeline: str,
    num: int,
    max_attempts: int | None = None,
    demo_style: str = "scripted",
    scene: dict | None = None,
    data: dict | None = None,
) -> Job:
    """The generation job of one cell: ``pipeline``'s method with ``selection``'s selection settings
    (the two methods share their eq. 4 weights, so strategy and select_per_subtask are what differ),
    from source demos in ``demo_style``, with the ``scene`` settings (e.g. the layout range) that
    every cell shares and the ``data`` settings (a preset's data recipe for the pipeline's method)."""
    base, cell = METHODS[PIPELINES[pipeline]], mixed(SELECTIONS[selection], PIPELINES[pipeline])
    settings = {
        f.name: getattr(cell, f.name)
        for f in fields(cell)
        if f.name not in ("strategy", "weights") and getattr(cell, f.name) != getattr(base, f.name)
    }
    if cell.weights != base.weights:
        raise ValueError("the methods' eq. 4 weights differ; generation_job would not carry them")
    return generation_job(
        task,
        cell.strategy,
        num,
        max_attempts=max_attempts,
        method=PIPELINES[pipeline],
        settings={**settings, **(data or {}), **(scene or {})},
        demo_style=demo_style,
    )


def ablation_jobs(cfg: AblationConfig) -> dict[tuple[str, str, str], tuple[Job, list[Job]]]:
    """(task, selection, pipeline) -> (generation job, evaluation jobs; none with ``attempts``)."""
    preset, seeds = cfg.settings()
    if cfg.attempts is not None and cfg.attempts < 1:
        raise ValueError(f"--attempts must be at least 1, got {cfg.attempts}")
    plan = {}
    for task in cfg.tasks:
        for pipeline in PIPELINES:
            for selection in SELECTIONS:
                data = preset.data_for(PIPELINES[pipeline], task, cfg.attempts)
                gen = ablation_job(task, selection, pipeline, cfg.attempts or preset.demos, cfg.attempts, data=data)
                plan[(task, selection, pipeline)] = (
                    gen,
                    [] if cfg.attempts else policy_jobs(gen, preset, seeds, cfg.episodes_for(task)),
                )
    return plan


def run_ablation(cfg: AblationConfig) -> pd.DataFrame:
    plan = ablation_jobs(cfg)
    run_jobs(plan_jobs(plan), cfg, "ablation jobs")
    table, per_episode = ablation_frame(plan, cfg.ledger)
    scale = f"{cfg.attempts} attempts per cell" if cfg.attempts else f"preset {cfg.preset}"
    write_tables(table, Path(cfg.out), "ablation", f"Selection x pipeline ({scale}, seed 0)")
    plot_smoothness(per_episode, Path(cfg.out) / "ablation_smoothness.png")
    return table


def _name(selection: str, pipeline: str) -> str:
    for label, method in (("MimicGen", "mimicgen"), ("AutoTrialGen", "autotrialgen")):
        if SELECTIONS[selection] == method and PIPELINES[pipeline] == method:
            return label
    return ""


def ablation_frame(plan, ledger: Path) -> tuple[pd.DataFrame, dict[tuple[str, str, str], list[float]]]:
    """The table (one row per task and cell) and each cell's per-episode smoothness, from the records
    there are: a cell without its generation record has no row, one without evaluation records no
    policy numbers, and an effect needs both of its cells."""
    cells, smooth, policy, at_end, records = {}, {}, {}, {}, {}
    for key, (gen, evals) in plan.items():
        if not has_record(gen, ledger):
            continue
        evals = with_records(evals, ledger)
        cells[key] = job_result(gen, ledger)
        smooth[key] = episode_smoothness(gen, ledger)
        policy[key] = episode_outcomes(evals, ledger) if evals else None
        at_end[key] = episode_outcomes(evals, ledger, "success_at_end")
        records[key] = " ".join(record_names([gen, *evals], ledger))
    rows = []
    for (task, selection, pipeline), r in cells.items():
        k, n = r["successes"], r["attempts"]
        low, high = wilson_interval(k, n)
        s_mean, s_low, s_high = mean_interval(smooth[(task, selection, pipeline)])
        row = dict(
            task=task,
            selection=selection,
            pipeline=pipeline,
            method=_name(selection, pipeline),
            attempts=n,
            generation_success=100 * k / n,
            generation_ci95_low=100 * low,
            generation_ci95_high=100 * high,
            smoothness_deg_s=s_mean,
            smoothness_ci95_low=s_low,
            smoothness_ci95_high=s_high,
            failures=", ".join(f"{reason} {count}" for reason, count in r["failures"].items()) or "none",
        )
        other_selection = (task, "random", pipeline) if selection == "weighted" else None
        other_pipeline = (task, selection, "MimicGen's") if pipeline == "ours" else None
        for effect, other in (("selection", other_selection), ("pipeline", other_pipeline)):
            base = other if other in cells else None
            row.update(_effects(effect, cells, smooth, policy, base, (task, selection, pipeline)))
        if policy[(task, selection, pipeline)] is not None:
            episodes = policy[(task, selection, pipeline)]
            pk, pn = sum(map(sum, episodes)), sum(map(len, episodes))
            p_low, p_high = wilson_interval(pk, pn)
            row.update(
                policy_success=100 * pk / pn,
                policy_ci95_low=100 * p_low,
                policy_ci95_high=100 * p_high,
                policy_episodes=pn,
                policy_success_at_end=pooled_percent(at_end[(task, selection, pipeline)]),
            )
        rows.append({**row, "records": records[(task, selection, pipeline)]})
    return pd.DataFrame(rows), smooth


DEFAULT_TWIN_COLUMNS = {
    "generation_success": "default_twin_success",
    "generation_ci95_low": "default_twin_ci95_low",
    "generation_ci95_high": "default_twin_ci95_high",
    "selection_effect_pts": "default_twin_selection_effect_pts",
    "p_selection": "p_default_twin_selection",
}


def beside_default_twin(study: pd.DataFrame, default: pd.DataFrame) -> pd.DataFrame:
    """``study``'s cells with the same cells of the default twin (default demos and layouts) beside
    them, where it has them: its generation success, interval and selection effect, and its records."""
    if study.empty or default.empty:
        return study
    keys = ["task", "selection", "pipeline"]
    twin = default[keys + list(DEFAULT_TWIN_COLUMNS) + ["records"]].rename(
        columns={**DEFAULT_TWIN_COLUMNS, "records": "default_twin_records"}
    )
    out = study.merge(twin, on=keys, how="left")
    out["records"] = [
        " ".join(r for r in (own, other) if isinstance(r, str))
        for own, other in zip(out["records"], out.pop("default_twin_records"))
    ]
    return out[[c for c in out.columns if c != "records"] + ["records"]]


def _effects(effect: str, cells, smooth, policy, base_key, key) -> dict[str, float]:
    """``key``'s cell minus ``base_key``'s: generation (points, Fisher's p), smoothness (deg/s, Welch's
    p) and policy success (points, bootstrap p) when trained; nan where there is no base cell."""
    out = {
        f"{effect}_effect_pts": np.nan,
        f"p_{effect}": np.nan,
        f"{effect}_effect_smoothness": np.nan,
        f"p_{effect}_smoothness": np.nan,
    }
    if policy[key] is not None:
        out.update({f"{effect}_effect_policy_pts": np.nan, f"p_{effect}_policy": np.nan})
    if base_key is None:
        return out
    (ka, na), (kb, nb) = [(cells[c]["successes"], cells[c]["attempts"]) for c in (base_key, key)]
    out[f"{effect}_effect_pts"] = 100 * (kb / nb - ka / na)
    out[f"p_{effect}"] = fisher_p(kb, nb, ka, na)
    if smooth[key] and smooth[base_key]:
        out[f"{effect}_effect_smoothness"] = float(np.mean(smooth[key]) - np.mean(smooth[base_key]))
        out[f"p_{effect}_smoothness"] = welch_p(smooth[key], smooth[base_key])
    if policy[key] is not None and policy[base_key] is not None:
        diff, p = bootstrap_difference_p(policy[base_key], policy[key])
        out.update({f"{effect}_effect_policy_pts": 100 * diff, f"p_{effect}_policy": p})
    return out


def plot_smoothness(per_episode: dict[tuple[str, str, str], list[float]], path: Path) -> None:
    """One histogram of per-episode smoothness per task (row) and cell (column)."""
    values, colors = {}, {}
    for (task, selection, pipeline), v in per_episode.items():
        name = _name(selection, pipeline)
        column = f"{selection} x {pipeline}" + (f" ({name})" if name else "")
        values[(task, column)] = v
        colors[column] = "tab:blue" if pipeline == "ours" else "tab:orange"
    histogram_grid(values, path, "smoothness (deg/s), per episode", colors)

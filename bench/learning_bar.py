"""Issue 30's learning bar: a ``cpu`` policy on mouse placement, trained on demos generated at a seed
nobody chose and evaluated on 30 episodes at another, succeeds in at least 80 %.

Both seeds are drawn at random when not given (from the operating system's entropy), so that no
developer can have tuned anything on them, and written to the report. The generation seed's attempts
(seed .. seed + 10 x demos + 20) lie in [100 000, 900 000), away from every seed the harness and the
benches use (generation from 0, re-targeted experts from 1 000 000, evaluation from 2 000 000 + 10 000
x its seed, evaluation seeds 0-2 taken). The jobs are the harness's, so each leaves its ledger record.
The report, ``bench/learning_bar.json``, holds the seeds, the success with its 95 % interval, a
one-sided binomial p against the bar, whether the bar is met, the training time, threads and what ran
beside it (``--note``).

It also crosses the bar's policy with Table I's (the preset's ``autotrialgen`` cell at the same policy
seed, trained on the demos generated from seed 0): each policy is evaluated on the other's episodes too, so
that a gap between the two says whether the data or the episodes cost it (``cross``: the four
evaluations, and Fisher's two-sided p between the two policies on each episode set).

    python bench/learning_bar.py [--generation-seed S] [--eval-seed E] [--policy-seed P]
        [--setting KEY=VALUE ...] [--recipe KEY=VALUE ...] [--table1-episodes N] [--out F] [--note "..."]

A second policy seed on the same two datasets (``--policy-seed 1 --out ...``) tells the data draw from the
training's randomness: a gap that stays with the data is the data's.
"""

from __future__ import annotations

import argparse
import json
import secrets
import sys
import time
from pathlib import Path

import torch
from scipy.stats import binomtest, fisher_exact

from atg_maniskill.cli import JOBS_RESUME_HINT, reported
from atg_maniskill.files import write_json
from atg_maniskill.harness.campaign import ACCEPT_REBUILT_HELP
from atg_maniskill.harness.config import PRESETS, HarnessConfig, Table1Config
from atg_maniskill.harness.jobs import Job, generation_job, train_job
from atg_maniskill.harness.launch import run_jobs
from atg_maniskill.harness.ledger import job_result
from atg_maniskill.harness.table1 import table1_jobs
from atg_maniskill.stats import wilson_interval

BAR = 0.80
GENERATION_SEEDS = (100_000, 900_000)
EVAL_SEEDS = (3, 10_000)


def _value(text: str):
    """A KEY=VALUE's value as JSON (numbers, true/false), else as the string it is."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _pairs(items: list[str], option: str) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"error: {option} takes KEY=VALUE, got {item!r}")
        out[key.replace("-", "_")] = _value(value)
    return out


def _successes(evaluation: Job, ledger: Path) -> dict:
    result = job_result(evaluation, ledger)
    n = result["episodes"]
    return dict(record=f"evaluate/{evaluation.key}", successes=round(result["success_once"] * n), episodes=n)


def cross_evaluations(bar: Job, table1: Job) -> dict[str, Job]:
    """The bar's evaluation and Table I's, and each policy on the other's episodes, named
    ``<policy>_policy_at_<episodes>_episodes``."""
    at_bar, at_table1 = bar.params, table1.params
    return dict(
        bar_policy_at_bar_episodes=bar,
        table1_policy_at_bar_episodes=Job("evaluate", dict(at_bar), table1.needs),
        bar_policy_at_table1_episodes=Job("evaluate", dict(at_table1), bar.needs),
        table1_policy_at_table1_episodes=table1,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="mouse_placement")
    parser.add_argument("--generation-seed", type=int, help="default: drawn at random in [100 000, 900 000)")
    parser.add_argument("--eval-seed", type=int, help="default: drawn at random in [3, 10 000)")
    parser.add_argument(
        "--policy-seed", type=int, default=0, help="the training seed of both policies (Table I's cell at it)"
    )
    parser.add_argument("--demos", type=int, default=100)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--table1-episodes", type=int, help="episodes of Table I's evaluation (default: the preset's)")
    parser.add_argument(
        "--preset", default="cpu", choices=sorted(PRESETS), help="harness preset: data and policy recipe"
    )
    parser.add_argument(
        "--setting", nargs="*", default=[], help="generation settings over the preset's, e.g. action_noise=0.05"
    )
    parser.add_argument(
        "--recipe", nargs="*", default=[], help="policy settings over the preset's, e.g. phase_cue=true"
    )
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--cache", type=Path, default=Path("results/cache"))
    parser.add_argument("--ledger", type=Path, default=Path("results/ledger"))
    parser.add_argument("--accept-rebuilt-elsewhere", action="store_true", help=ACCEPT_REBUILT_HELP)
    parser.add_argument("--out", type=Path, default=Path("bench/learning_bar.json"))
    parser.add_argument("--note", default="", help="what else ran on the machine")
    args = parser.parse_args()
    gen_seed = args.generation_seed
    if gen_seed is None:
        gen_seed = GENERATION_SEEDS[0] + secrets.randbelow(GENERATION_SEEDS[1] - GENERATION_SEEDS[0])
    eval_seed = (
        args.eval_seed
        if args.eval_seed is not None
        else EVAL_SEEDS[0] + secrets.randbelow(EVAL_SEEDS[1] - EVAL_SEEDS[0])
    )
    preset = PRESETS[args.preset]
    settings = {**(preset.data_for("autotrialgen", args.task) or {}), **_pairs(args.setting, "--setting")}
    recipe = {**preset.recipe, **_pairs(args.recipe, "--recipe")}
    gen = generation_job(args.task, "weighted", args.demos, settings=settings or None, seed=gen_seed)
    training = train_job(gen, preset.policy, args.demos, args.policy_seed, **recipe)
    evaluation = Job("evaluate", dict(episodes=args.episodes, seed=eval_seed), (training,))
    table1_cfg = Table1Config(
        preset=args.preset, tasks=[args.task], seeds=[args.policy_seed], episodes=args.table1_episodes
    )
    cross = cross_evaluations(evaluation, table1_jobs(table1_cfg)[(args.task, "autotrialgen")][1][0])
    print(f"{args.task}: generation seed {gen_seed}, evaluation seed {eval_seed}")
    started = time.perf_counter()
    cfg = HarnessConfig(
        workers=args.workers,
        cache=args.cache,
        ledger=args.ledger,
        accept_rebuilt_elsewhere=args.accept_rebuilt_elsewhere,
    )
    # Table I's policy first: its checkpoint may be cached already, and a stop during the bar's training
    # then keeps its evaluations
    table1_side = [cross["table1_policy_at_table1_episodes"], cross["table1_policy_at_bar_episodes"]]
    run_jobs(table1_side, cfg, "Table I's policy on both episode sets")
    run_jobs([evaluation], cfg, "learning bar")
    run_jobs(list(cross.values()), cfg, "crossed with Table I's policy")
    crossed = {name: _successes(job, args.ledger) for name, job in cross.items()}
    pairs = {  # per episode set: the bar's policy, Table I's
        episodes: tuple(crossed[f"{policy}_policy_at_{episodes}_episodes"] for policy in ("bar", "table1"))
        for episodes in ("bar", "table1")
    }
    for episodes, (a, b) in pairs.items():
        table = [[a["successes"], a["episodes"] - a["successes"]], [b["successes"], b["episodes"] - b["successes"]]]
        crossed[f"p_policies_at_{episodes}_episodes"] = fisher_exact(table).pvalue
    result, trained = job_result(evaluation, args.ledger), job_result(training, args.ledger)
    k, n = round(result["success_once"] * result["episodes"]), result["episodes"]
    low, high = wilson_interval(k, n)
    report = dict(
        task=args.task,
        generation_seed=gen_seed,
        eval_seed=eval_seed,
        policy_seed=args.policy_seed,
        demos=args.demos,
        generation_settings=settings,
        preset=args.preset,
        recipe=training.params["policy"],
        records=[f"{j.kind}/{j.key}" for j in (gen, training, evaluation)],
        successes=k,
        episodes=n,
        success_once=k / n,
        ci95=[low, high],
        success_at_end=result["success_at_end"],
        bar=BAR,
        met=k / n >= BAR,
        p_below_bar=binomtest(k, n, BAR, alternative="less").pvalue,
        cross=crossed,
        train_s=trained["train_s"],
        threads=torch.get_num_threads(),
        wall_s=round(time.perf_counter() - started, 1),
        note=args.note,
    )
    write_json(args.out, report)
    print(
        f"{args.task}: {k}/{n} = {100 * k / n:.0f} % [{100 * low:.0f}, {100 * high:.0f}]; bar {100 * BAR:.0f} %: "
        f"{'met' if report['met'] else 'not met'}"
    )
    for episodes, (a, b) in pairs.items():
        print(
            f"  on the {episodes} episodes: the bar's policy {a['successes']}/{a['episodes']}, Table I's "
            f"{b['successes']}/{b['episodes']} (Fisher p = {crossed[f'p_policies_at_{episodes}_episodes']:.2g})"
        )


if __name__ == "__main__":
    sys.exit(reported(main, JOBS_RESUME_HINT))

"""The learning benchmark (``make bench-learning``, issues 16 and 30): for each task, train a harness
preset's policy on its generated ``autotrialgen`` demos (the preset's data and policy recipe), evaluate
it, and write ``bench/learning.json`` and ``bench/learning.png`` (success against training time, and
the loss).

Per task: the harness's generation, training and evaluation jobs, which are Table I's ``autotrialgen``
jobs at policy seed 0 (each leaves its ledger record), the training taking snapshots
(``--curve-points`` of them, each evaluated on ``--curve-episodes`` episodes), a few filmed episodes
of the final policy, and the open-loop action error on the training demos. The snapshots leave the
final weights as they are, so neither the bench nor ``atg table1`` trains or evaluates the policy
twice. Every step resumes: a rerun skips what is done. Run it on an idle machine; each task's entry
records what ran beside it only if you say so (``--note``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

from atg_maniskill.cli import JOBS_RESUME_HINT, reported
from atg_maniskill.files import locked, write_json
from atg_maniskill.harness import campaign
from atg_maniskill.harness.config import PRESETS, HarnessConfig
from atg_maniskill.harness.jobs import TRAIN_RESULT, building, cached_result, commit_result, earlier_work_s, policy_jobs
from atg_maniskill.harness.launch import run_jobs
from atg_maniskill.harness.ledger import machine, record_job
from atg_maniskill.harness.table1 import method_job
from atg_maniskill.policy.checkpoint import load_checkpoint
from atg_maniskill.policy.config import EvaluateConfig, OpenLoopConfig, PolicyConfig, TrainConfig
from atg_maniskill.policy.diagnose import open_loop_error
from atg_maniskill.policy.rollout import evaluate, report_path
from atg_maniskill.policy.train import train
from atg_maniskill.report import save_figure
from atg_maniskill.stats import wilson_interval

TARGETS = {
    "button_pressing": 0.95,
    "mouse_placement": 0.90,
    "cup_hanging": 0.70,
    "beverage_placement": 0.60,
    "storage_box_t0": 0.50,
    "tea_pouring": 0.50,
    "storage_box_t1": 0.25,
    "storage_box_t2": 0.10,
}
"""success_once targets of issue 30 (2-core machine, 2 threads, idle, <= 45 minutes of training per
policy, <= 500 generated demos): the paper's GPU-scale success, reached at CPU scale."""


def rate(report: dict) -> dict:
    """An evaluation's success once and at its end (the task still done at the last step: an object that
    stays placed, a button still down), each with its Wilson interval."""
    k, n = round(report["success_once"] * report["episodes"]), report["episodes"]
    held = round(report["success_at_end"] * n)
    return dict(
        successes=k,
        episodes=n,
        success_once=k / n,
        ci95=list(wilson_interval(k, n)),
        held_at_end=held,
        success_at_end=held / n,
        at_end_ci95=list(wilson_interval(held, n)),
        subtask_once=report["subtask_once"],
        crashed=report["crashed"],
    )


def evaluated(cfg: EvaluateConfig) -> dict:
    """The evaluation's report: the one on disk if it has these settings, else a fresh run."""
    path = report_path(cfg)
    if path.is_file():
        report = json.loads(path.read_text())
        if report["episodes"] == cfg.episodes and sum("video" in e for e in report["per_episode"]) >= cfg.videos:
            return report
    return evaluate(cfg)


def bench_task(task: str, args: argparse.Namespace) -> dict:
    preset = PRESETS[args.preset]
    demos = args.demos or preset.demos
    episodes = args.episodes or preset.episodes_for(task)
    gen = method_job(task, "autotrialgen", demos, preset.data_for("autotrialgen", task))
    harness = HarnessConfig(
        tasks=[task],
        workers=args.workers,
        cache=args.cache,
        ledger=args.ledger,
        accept_rebuilt_elsewhere=args.accept_rebuilt_elsewhere,
        rebuild_successes_only=args.rebuild_successes_only,
    )
    run_jobs([gen], harness, f"{task}: generate", artifacts=True)
    dataset = gen.folder(args.cache)
    (evaluation,) = policy_jobs(gen, preset, [0], episodes, demos, recipe={"iters": args.iters} if args.iters else None)
    training = evaluation.needs[0]
    ckpt = training.folder(args.cache)
    policy = PolicyConfig(**training.params["policy"])
    iters = policy.iters
    with building(training, args.cache):
        trained_here = cached_result(training, args.cache) is None
        if trained_here:
            load, start, earlier = os.getloadavg(), time.perf_counter(), earlier_work_s(training, args.cache)
            summary = train(
                TrainConfig(
                    dataset,
                    ckpt,
                    seed=0,
                    demos=demos,
                    snapshot_every=iters // args.curve_points,
                    eval_episodes=args.curve_episodes,
                    eval_workers=args.workers,
                    resume=(ckpt / "train_state.json").is_file(),
                    skills=training.needs[1].folder(args.cache) / "skills" if len(training.needs) > 1 else None,
                ),
                policy,
            )
            commit_result(training, args.cache, {k: summary[k] for k in TRAIN_RESULT})
            made = machine(time.perf_counter() - start, load, 1, torch.get_num_threads(), earlier)
            record_job(training, args.cache, args.ledger, made)
    if not trained_here and not (ckpt / "snapshots").is_dir():
        print(
            f"{task}: its training was cached without snapshots (by another harness run): the curve has "
            f"its final point only; remove {ckpt} to train again with them"
        )
    _, summary = load_checkpoint(ckpt)
    curve = []
    for snap in sorted((ckpt / "snapshots").iterdir()) if (ckpt / "snapshots").is_dir() else []:
        report = evaluated(EvaluateConfig(snap, episodes=args.curve_episodes, seed=0, workers=args.workers))
        curve.append(dict(iteration=int(snap.name), train_s=load_checkpoint(snap)[1]["train_s"], **rate(report)))
    run_jobs([evaluation], harness, f"{task}: evaluate")
    final = rate(json.loads((evaluation.folder(args.cache) / "eval.json").read_text()))
    if args.videos:  # the first episodes of the final evaluation again, filmed
        evaluated(EvaluateConfig(ckpt, episodes=args.videos, seed=0, workers=args.workers, videos=args.videos))
    curve.append(dict(iteration=iters, train_s=summary["train_s"], **final))
    fit = open_loop_error(OpenLoopConfig(ckpt, dataset, episodes=args.open_loop_episodes))
    losses = loss_curve(ckpt)
    target = TARGETS.get(task)
    return dict(
        task=task,
        records=dict(
            dataset=f"generate/{gen.key}", training=f"train/{training.key}", evaluation=f"evaluate/{evaluation.key}"
        ),
        note=args.note,
        demos=demos,
        preset=args.preset,
        data_recipe=preset.data_for("autotrialgen", task) or {},
        policy=summary["policy"],
        train_s=summary["train_s"],
        loss_first=summary["loss_first"],
        loss_last=summary["loss_last"],
        final=final,
        target=target,
        target_met=None if target is None else final["success_once"] >= target,
        curve=curve,
        loss_curve=dict(every=LOSS_EVERY, mean=losses),
        open_loop_training_demos=dict(episodes=fit["episodes"], first_action=fit["first_action"], chunk=fit["chunk"]),
    )


LOSS_EVERY = 100


def loss_curve(ckpt: Path) -> list[float]:
    """The training loss from the run's TensorBoard log, averaged over each LOSS_EVERY iterations."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(ckpt), size_guidance={"scalars": 0})
    events.Reload()
    loss = {e.step: e.value for e in events.Scalars("train/loss")}
    values = np.array([loss[k] for k in sorted(loss)])
    return [float(values[i : i + LOSS_EVERY].mean()) for i in range(0, len(values), LOSS_EVERY)]


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(results)
    fig, axes = plt.subplots(2, len(tasks), figsize=(3.6 * len(tasks), 6), squeeze=False)
    for i, task in enumerate(tasks):
        r = results[task]
        t = [p["train_s"] / 60 for p in r["curve"]]
        axes[0, i].errorbar(
            t,
            [100 * p["success_once"] for p in r["curve"]],
            fmt="o-",
            yerr=np.abs(
                np.array([[100 * p["ci95"][0], 100 * p["ci95"][1]] for p in r["curve"]]).T
                - [100 * p["success_once"] for p in r["curve"]]
            ),
            capsize=3,
        )
        if r["target"] is not None:
            axes[0, i].axhline(100 * r["target"], ls="--", c="gray", lw=1)
        axes[0, i].set(title=f"{task} ({r['preset']})", xlabel="training time (min)", ylim=(-3, 103))
        loss = r["loss_curve"]
        axes[1, i].semilogy(np.arange(len(loss["mean"])) * loss["every"], loss["mean"])
        axes[1, i].set(xlabel="iteration")
    axes[0, 0].set_ylabel("success_once (%), 95 % interval")
    axes[1, 0].set_ylabel("training loss")
    fig.tight_layout()
    save_figure(fig, path)


def save_entry(out: Path, task: str, entry: dict) -> None:
    """Put one task's entry into ``out`` and redraw its figure, under a lock: two benches on different
    tasks may run at once, and each must keep the other's entries."""
    with locked(out.parent / f".{out.name}.lock"):
        results = json.loads(out.read_text())["tasks"] if out.is_file() else {}
        results[task] = entry
        host = dict(cpus=os.cpu_count(), platform=platform.platform(), python=platform.python_version())
        write_json(out, dict(machine=host, tasks=results))
        plot(results, out.with_suffix(".png"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(TARGETS))
    parser.add_argument(
        "--preset", default="cpu", choices=sorted(PRESETS), help="harness preset: data and policy recipe"
    )
    parser.add_argument("--iters", type=int, help="override the preset's iteration count")
    parser.add_argument("--demos", type=int, help="generated demos to train on (default: the preset's)")
    parser.add_argument(
        "--episodes", type=int, help="evaluation episodes of the final policy, seed 0 (default: the preset's)"
    )
    parser.add_argument(
        "--curve-points", type=int, default=4, help="evaluations along training (the last is the final one)"
    )
    parser.add_argument("--curve-episodes", type=int, default=20, help="episodes per earlier evaluation")
    parser.add_argument("--open-loop-episodes", type=int, default=20, help="training demos for the open-loop error")
    parser.add_argument("--videos", type=int, default=4, help="episodes of the final evaluation filmed")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cache", type=Path, default=Path("results/cache"))
    parser.add_argument("--ledger", type=Path, default=Path("results/ledger"), help="results ledger (committed)")
    parser.add_argument("--accept-rebuilt-elsewhere", action="store_true", help=campaign.ACCEPT_REBUILT_HELP)
    parser.add_argument("--rebuild-successes-only", action="store_true", help=campaign.SUCCESSES_ONLY_HELP)
    parser.add_argument("--out", type=Path, default=Path("bench/learning.json"))
    parser.add_argument("--note", default="", help="what else ran on the machine, recorded beside these tasks' numbers")
    args = parser.parse_args()
    for task in args.tasks:
        started = time.perf_counter()
        entry = bench_task(task, args) | dict(bench_wall_s=round(time.perf_counter() - started, 1))
        save_entry(args.out, task, entry)
        r = entry["final"]
        print(
            f"{task}: success_once {r['successes']}/{r['episodes']} ({100 * r['success_once']:.0f} % "
            f"[{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]); target {entry['target']}"
        )


if __name__ == "__main__":
    sys.exit(reported(main, JOBS_RESUME_HINT))

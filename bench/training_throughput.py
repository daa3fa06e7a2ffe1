"""Training throughput on this machine (issue 30's "iterations per CPU-minute" and "iterations that
fit 45 minutes"): iterations and samples per second of the Diffusion Policy's training loop, for each
thread count, batch size and noise network asked for, on a task's Table I ``autotrialgen`` dataset.

Each setting trains twice from scratch, ``--warmup`` and ``--warmup + --iters`` iterations, and the
difference of the two wall times over ``--iters`` is the time per iteration: setup (windows,
normalizers, the first allocations) cancels out. The report, ``bench/training_throughput.json``, holds
each setting's rate, the iterations 45 minutes afford, the machine's load before the bench started,
and what ran beside it (``--note``). Run it on an idle machine: two cores shared with a training
measure nothing.

    python bench/training_throughput.py [--tasks T ...] [--threads 1 2] [--batch 64] [--networks cpu]
        [--compile] [--dataset DIR] [--note "..."]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import replace
from itertools import product
from pathlib import Path

import torch

from atg_maniskill.envs.spec import load_spec
from atg_maniskill.files import write_json
from atg_maniskill.harness.config import PRESETS
from atg_maniskill.harness.table1 import method_job
from atg_maniskill.policy.config import PolicyConfig, recipe
from atg_maniskill.policy.data import Demos, load_demos
from atg_maniskill.policy.train import fit

BUDGET_S = 45 * 60
"""Issue 30's training budget per policy."""


def seconds_per_iteration(demos: Demos, pcfg: PolicyConfig, warmup: int, iters: int, compiled: bool) -> float:
    """Wall seconds per training iteration, setup excluded (two trainings' difference). A compiled
    network is first compiled in an untimed training, so that both timed ones find the compiler's
    cache alike."""
    walls = []
    for total in ((warmup,) if compiled else ()) + (warmup, warmup + iters):
        started = time.perf_counter()
        fit(demos, replace(pcfg, iters=total, warmup_steps=min(pcfg.warmup_steps, total)), compile_net=compiled)
        walls.append(time.perf_counter() - started)
    walls = walls[-2:]
    return max(walls[1] - walls[0], 1e-9) / iters


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=["mouse_placement", "storage_box_t0"])
    parser.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--batch", nargs="+", type=int, default=[64])
    parser.add_argument("--networks", nargs="+", default=["cpu"], help="noise networks: cpu (U-Net), mlp, ...")
    parser.add_argument("--compile", action="store_true", help="also time each setting through torch.compile")
    parser.add_argument("--iters", type=int, default=100, help="timed iterations per setting")
    parser.add_argument("--warmup", type=int, default=20, help="iterations whose time is subtracted")
    parser.add_argument(
        "--preset", default="cpu", choices=sorted(PRESETS), help="harness preset: its dataset and recipe"
    )
    parser.add_argument("--dataset", type=Path, help="train on this dataset folder instead (one task)")
    parser.add_argument("--cache", type=Path, default=Path("results/cache"))
    parser.add_argument("--out", type=Path, default=Path("bench/training_throughput.json"))
    parser.add_argument("--note", default="", help="what else ran on the machine")
    args = parser.parse_args()
    if args.dataset is not None and len(args.tasks) != 1:
        raise SystemExit("error: --dataset trains one task: give --tasks with the one task it holds")
    if min(args.threads + args.batch) < 1 or args.iters < 1 or args.warmup < 1:
        raise SystemExit("error: --threads, --batch, --iters and --warmup must be at least 1")
    preset = PRESETS[args.preset]
    load_before = os.getloadavg()
    rows = []
    for task in args.tasks:
        dataset = args.dataset or method_job(
            task, "autotrialgen", preset.demos, preset.data_for("autotrialgen", task)
        ).folder(args.cache)
        if not (dataset / "trajectory.h5").is_file():
            raise SystemExit(
                f"error: {dataset}: no trajectory.h5; generate the dataset first "
                f"(python bench/learning.py --tasks {task}, or atg table1 --preset {args.preset})"
            )
        base = recipe(preset.policy, **preset.recipe)
        if base.uses_phase:
            raise SystemExit(f"error: preset {args.preset}'s recipe needs the phase source; this bench loads none")
        demos = load_demos(dataset, list(load_spec(task).objects), preset.demos, base.tcp_in_object_frames)
        for network in args.networks:
            for batch in args.batch:
                for threads, compiled in product(args.threads, (False, True) if args.compile else (False,)):
                    torch.set_num_threads(threads)
                    pcfg = replace(base, network=network, batch_size=batch)
                    s = seconds_per_iteration(demos, pcfg, args.warmup, args.iters, compiled)
                    row = dict(
                        task=task,
                        network=network,
                        batch_size=batch,
                        threads=threads,
                        compiled=compiled,
                        iters_per_s=round(1 / s, 3),
                        samples_per_s=round(batch / s, 1),
                        iters_in_45_min=int(BUDGET_S / s),
                    )
                    rows.append(row)
                    print(
                        f"{task} {network} batch {batch} threads {threads}{' compiled' if compiled else ''}: "
                        f"{row['iters_per_s']:.2f} it/s, "
                        f"{row['iters_in_45_min']} iterations in 45 min"
                    )
    write_json(
        args.out,
        dict(
            preset=args.preset,
            policy=preset.policy,
            timed_iters=args.iters,
            warmup_iters=args.warmup,
            rows=rows,
            machine=dict(cpus=os.cpu_count(), processor=platform.processor() or platform.machine()),
            load_average_before=[round(x, 2) for x in load_before],
            torch=torch.__version__,
            note=args.note,
        ),
    )


if __name__ == "__main__":
    main()

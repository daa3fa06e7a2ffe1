"""What sets one generated dataset apart from another, for a policy learning from it (issue 30): per
dataset, the demos' length, when the gripper first closes (its spread says whether the phases are
time-locked), how far the commanded tcp moves per step, and which way the grasp faces (the share of
grasps whose tool x axis points along the grasped object's +x: two grasp modes 180 deg apart show as
a share between 0 and 1), how far apart the demos' approaches run in the grasped object's frame
(the RMS distance of the tcp from the demos' mean position there, k steps before the first close:
demos that replay one object-relative path have a small spread), and its demos' largest difference
from the baseline's (``demo_difference``; null where their lengths differ). The datasets are the
trainability table's (``campaign.trainability_plan``), read from the harness caches; the JSON report
goes to ``--out``.

    python scripts/diagnostics/dataset_profile.py [--tasks mouse_placement] [--cache results/cache ...]
        --out docs/results/dataset_profile.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from atg_maniskill.demos.dataset_reader import demo_difference, read_dataset
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.files import write_json
from atg_maniskill.geometry import pose_in_frame
from atg_maniskill.harness import campaign
from atg_maniskill.harness.jobs import Job

APPROACH_STEPS = (10, 20, 40, 60)
"""Steps before the first close at which the approach's spread is measured (where every demo is that long)."""


def profile(episodes: list[dict], grasped: str) -> dict:
    lengths = np.array([len(e["actions"]) for e in episodes])
    close = np.array([int(np.flatnonzero(np.asarray(e["gripper_cmd"]) < 0)[0]) for e in episodes])
    steps = np.concatenate([np.linalg.norm(np.diff(np.asarray(e["tcp_cmd"])[:, :3], axis=0), axis=1) for e in episodes])

    def tcp_in_object(e: dict, t: int) -> np.ndarray:
        return pose_in_frame(e["tcp_pose"][t], e["object_poses"][grasped][t])

    along = [tcp_in_object(e, t)[0, 0] > 0 for e, t in zip(episodes, close)]
    spread = {}
    for k in APPROACH_STEPS:
        points = np.array([tcp_in_object(e, t - k)[:3, 3] for e, t in zip(episodes, close) if t >= k])
        if len(points) == len(episodes):
            spread[str(k)] = round(float(1000 * np.sqrt(((points - points.mean(0)) ** 2).sum(1).mean())), 1)
    return dict(
        demos=len(episodes),
        length_mean=round(float(lengths.mean()), 1),
        length_range=[int(lengths.min()), int(lengths.max())],
        first_close_step_mean=round(float(close.mean()), 1),
        first_close_step_std=round(float(close.std()), 1),
        tcp_step_mm_mean=round(float(1000 * steps.mean()), 2),
        tcp_step_mm_p99=round(float(1000 * np.percentile(steps, 99)), 2),
        grasp_along_object_x_share=round(float(np.mean(along)), 3),
        approach_spread_mm_by_steps_before_close=spread,
    )


def cached_dataset(gen: Job, caches: list[Path]) -> Path | None:
    """The first of ``caches`` that holds the generation job's dataset."""
    return next((gen.folder(c) for c in caches if (gen.folder(c) / "trajectory.h5").exists()), None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["mouse_placement"])
    parser.add_argument(
        "--cache",
        type=Path,
        nargs="+",
        default=[Path("results/cache"), Path("results/cache/comparisons")],
        help="harness caches, searched in order (the second: where policy_comparisons.py builds the data it "
        "compares with)",
    )
    parser.add_argument("--out", type=Path, required=True, help="JSON report")
    args = parser.parse_args()
    report = {}
    cells = campaign.trainability_plan(args.tasks)
    baselines: dict[str, list[dict]] = {}  # task -> the baseline's episodes, read once
    for (task, source), (gen, _) in cells.items():
        folder = cached_dataset(gen, args.cache)
        if folder is None:
            print(f"{task} / {source}: in no cache ({gen.kind}/{gen.key}), left out")
            continue
        _, episodes = read_dataset(folder)
        if task not in baselines:
            baseline = cells[(task, campaign.TRAINABILITY_BASELINE)][0]
            if (where := cached_dataset(baseline, args.cache)) is None:
                raise SystemExit(f"{task}: its baseline's data ({baseline.kind}/{baseline.key}) is in no cache")
            baselines[task] = read_dataset(where)[1]
        row = profile(episodes, load_spec(task).subtasks[0].object)
        row["max_difference_from_baseline"] = demo_difference(baselines[task], episodes)
        report.setdefault(task, {})[source] = dict(record=f"{gen.kind}/{gen.key}", **row)
        print(f"{task} / {source}: {row}")
    write_json(args.out, report)


if __name__ == "__main__":
    main()

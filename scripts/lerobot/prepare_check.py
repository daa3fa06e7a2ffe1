"""Our half of ``make lerobot-check`` (runs in the project's venv): generate a button dataset (20
demos) and a storage-box T0 dataset (3 demos) through the harness's jobs, export both with
``atg export --to lerobot`` (button with the global camera as video), and write what LeRobot's loader
must give back (``expected.npz``: per-episode lengths, actions, states, object poses; the first
episode's rendered frames) beside each export.

    python scripts/lerobot/prepare_check.py [ROOT]   (default runs/lerobot-check)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.demos.export_lerobot import export_lerobot, render_frames
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.harness.config import HarnessConfig
from atg_maniskill.harness.jobs import generation_job
from atg_maniskill.harness.launch import run_jobs

DATASETS = {"button_pressing": (20, True), "storage_box_t0": (3, False)}
"""Task -> (generated demos, with video)."""


def main() -> None:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/lerobot-check")
    cfg = HarnessConfig(cache=root / "cache", ledger=root / "ledger", workers=2)
    for task, (num, video) in DATASETS.items():
        job = generation_job(task, "weighted", num)
        run_jobs([job], cfg, f"{task} dataset")
        dataset = job.folder(cfg.cache)
        start = time.perf_counter()
        export = export_lerobot(dataset, root / "exports" / task, video=video).parents[1]
        _, episodes = read_dataset(dataset)
        objects = list(load_spec(task).objects)
        expected = dict(
            lengths=np.array([len(e["actions"]) for e in episodes]),
            action=np.concatenate([np.c_[e["tcp_cmd"], e["gripper_cmd"]] for e in episodes]),
            env_action=np.concatenate([e["actions"] for e in episodes]),
            state=np.concatenate([np.c_[e["qpos"][:-1], e["tcp_pose"][:-1]] for e in episodes]),
            env_state=np.concatenate(
                [np.concatenate([e["object_poses"][o][:-1] for o in objects], 1) for e in episodes]
            ),
        )
        if video:
            expected["first_episode_frames"] = render_frames(dataset, "maniskill", episodes=1)[0]
        np.savez_compressed(export / "expected.npz", **expected)
        print(f"{task}: exported {len(episodes)} episodes to {export} in {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()

"""Benchmarks written to a JSON file (``make bench``): simulation and kinematics throughput.

Numbers depend on the machine; the file records which one (CPU count, platform) beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import atg_maniskill  # noqa: F401
from atg_maniskill.agents import kinematics as kin
from atg_maniskill.agents.ur10_robotiq import REST_QPOS
from atg_maniskill.envs.spec import load_spec, task_names


def control_steps_per_s(env_id: str, control_mode: str, steps: int = 300) -> float:
    """Env steps/s holding a fixed target (state obs, CPU physics), after one warm-up step."""
    env = gym.make(env_id, control_mode=control_mode)
    env.reset(seed=0)
    if control_mode == "pd_joint_pos":
        action = np.r_[REST_QPOS, 1.0]
    else:
        from scipy.spatial.transform import Rotation

        T = kin.fk(REST_QPOS)
        action = np.r_[T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_euler("XYZ"), 1.0]
    action = action.astype(np.float32)
    env.step(action)
    start = time.perf_counter()
    for _ in range(steps):
        env.step(action)
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def expert_steps_per_s(task: str) -> float:
    """Control steps/s while the scripted expert runs a source demo (physics + IK + recording)."""
    from atg_maniskill.demos.collect import attempt, demo_env_kwargs

    spec = load_spec(task)
    env = gym.make(spec.env_id, **demo_env_kwargs())
    demo = spec.source_demos[0]
    options = {"object_poses": {n: list(p) for n, p in demo.object_poses.items()}}
    start = time.perf_counter()
    episode = attempt(env, spec, demo.variant, seed=0, options=options)
    rate = len(episode.recording.actions) / (time.perf_counter() - start)
    env.close()
    return rate


def _us_per_call(fn, repeats: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats * 1e6


def kinematics_timings() -> dict[str, float]:
    rng = np.random.default_rng(0)
    q1 = rng.uniform(-np.pi, np.pi, 6)
    q1000 = rng.uniform(-np.pi, np.pi, (1000, 6))
    poses = kin.fk(q1000)
    it = iter(range(10**9))
    return {
        "ik_us_per_solve": _us_per_call(lambda: kin.ik(poses[next(it) % 1000], q_seed=q1), 500),
        "ik_us_per_1000_solves": _us_per_call(lambda: [kin.ik(T, q_seed=q1) for T in poses], 3),
        "manipulability_us_batch_1": _us_per_call(lambda: kin.manipulability(q1), 2000),
        "manipulability_us_batch_1000": _us_per_call(lambda: kin.manipulability(q1000), 200),
        "fk_us_batch_1": _us_per_call(lambda: kin.fk(q1), 2000),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("bench/results.json"))
    args = parser.parse_args()
    results = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
        "control_steps_per_s": {
            f"ATG-EmptyTable-v1/{mode}": control_steps_per_s("ATG-EmptyTable-v1", mode)
            for mode in ("pd_joint_pos", "pd_ee_pose")
        },
        "task_control_steps_per_s": {
            f"{spec.env_id}/pd_joint_pos": control_steps_per_s(spec.env_id, "pd_joint_pos")
            for spec in map(load_spec, task_names())
        },
        "expert_steps_per_s": {task: expert_steps_per_s(task) for task in task_names()},
        "kinematics": kinematics_timings(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(results, indent=2) + "\n")
    tmp.replace(args.out)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()

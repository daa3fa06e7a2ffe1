"""Benchmarks written to a JSON file (``make bench``): simulation, kinematics and generation throughput.

Numbers depend on the machine; the file records which one (CPU count, platform) beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import replace
from functools import partial
from pathlib import Path

import gymnasium as gym
import numpy as np

import atg_maniskill  # noqa: F401
from atg_maniskill.agents import kinematics as kin
from atg_maniskill.agents.ur10_robotiq import REST_QPOS
from atg_maniskill.envs.spec import load_spec, task_names
from atg_maniskill.files import write_json


def control_steps_per_s(env_id: str, control_mode: str, steps: int = 300) -> float:
    """Env steps/s holding a fixed target (state obs, CPU physics), after one warm-up step."""
    env = gym.make(env_id, control_mode=control_mode)
    env.reset(seed=0)
    if control_mode == "pd_joint_pos":
        action = np.r_[REST_QPOS, 1.0]
    else:
        from atg_maniskill.geometry import matrix_to_ee_pose_action

        T = kin.fk(REST_QPOS)
        action = np.r_[matrix_to_ee_pose_action(T), 1.0]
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


def skill_library(task: str, folder: Path) -> Path:
    """Source demos and their synth decomposition, built afresh under ``folder``."""
    from atg_maniskill.decompose.pipeline import decompose
    from atg_maniskill.demos.collect import collect_source

    collect_source(task, folder / "source")
    decompose(load_spec(task), folder / "source", folder / "skills")
    return folder / "skills"


def generation_throughput(task: str, skills: Path, attempts: int, workers: int, folder: Path) -> dict[str, float]:
    """Demos/min and attempts/min of ``atg generate`` over a fixed number of attempts, each run a fresh
    command as a user starts it, so worker start-up counts in full every time."""
    import subprocess
    import sys

    out = folder / f"{task}-w{workers}"
    # --num equal to --max-attempts: exactly that many attempts (the exit status says whether all succeeded)
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "atg_maniskill.cli",
            "generate",
            task,
            "--num",
            str(attempts),
            "--max-attempts",
            str(attempts),
            "--workers",
            str(workers),
            "--skills",
            str(skills),
            "--out",
            str(out),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
    )
    if not (out / "stats.json").is_file():
        raise RuntimeError(f"atg generate {task} failed: {run.stderr[-2000:]}")
    stats = json.loads((out / "stats.json").read_text())
    minutes = stats["wall_s"] / 60
    return {
        "attempts": stats["attempts"],
        "successes": stats["successes"],
        "wall_s": stats["wall_s"],
        "attempts_per_min": stats["attempts"] / minutes,
        "demos_per_min": stats["successes"] / minutes,
    }


def generator_vs_ceiling(task: str, skills: Path, attempts: int) -> dict[str, float]:
    """Control steps/s of the generator's execution (selection, transitions, IK, discriminators, recording)
    beside a bare ``env.step`` loop replaying the same joint targets in the same scenes (resets excluded).
    The bare loop runs the env as a user makes it (state observations, dense reward); the generator
    runs its own lean env (no observations, no reward), which is part of what is measured. Each
    success is replayed right after its attempt, so a change in machine load hits both sides alike."""
    from atg_maniskill.demos.collect import demo_env_kwargs
    from atg_maniskill.generate.attempt import Attempter
    from atg_maniskill.generate.config import AttemptOptions
    from atg_maniskill.generate.skills import load_library

    spec = load_spec(task)
    attempter = Attempter(spec, load_library(skills, spec), AttemptOptions())
    bare = gym.make(spec.env_id, **demo_env_kwargs(randomize_dynamics=True))
    gen_steps, gen_s, bare_steps, bare_s = 0, 0.0, 0, 0.0
    for i in range(attempts):
        start = time.perf_counter()
        attempter.env.reset(seed=i, options=dict(reconfigure=True))
        reset_s = time.perf_counter() - start
        start = time.perf_counter()
        outcome, episode = attempter.run(i, i)  # resets again inside: that reset's time is taken off
        gen_s += time.perf_counter() - start - reset_s
        gen_steps += outcome.steps
        if episode is None:
            continue
        bare.reset(seed=i, options=dict(reconfigure=True))
        start = time.perf_counter()
        for action in episode.recording.actions:
            bare.step(action)
        bare_s += time.perf_counter() - start
        bare_steps += len(episode.recording.actions)
    attempter.close()
    bare.close()
    generator, ceiling = gen_steps / gen_s, bare_steps / bare_s
    return {"generator_steps_per_s": generator, "bare_env_step_per_s": ceiling, "ratio": generator / ceiling}


def generation_benchmarks() -> dict[str, dict]:
    import tempfile

    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for task, attempts in (("button_pressing", 480), ("storage_box_t0", 24)):
            skills = skill_library(task, Path(tmp) / task)
            runs = {f"workers_{w}": generation_throughput(task, skills, attempts, w, Path(tmp)) for w in (1, 2)}
            runs["speedup_2_vs_1"] = runs["workers_2"]["attempts_per_min"] / runs["workers_1"]["attempts_per_min"]
            runs["execution"] = generator_vs_ceiling(task, skills, max(4, attempts // 4))
            results[task] = runs
    return results


def policy_benchmarks() -> dict[str, dict[str, float]]:
    """Per preset: inference latency of one action chunk (DDIM, the preset's steps) and training samples/s,
    on the CPU with button pressing's observation size (27)."""
    import torch

    from atg_maniskill.policy.config import PRESETS
    from atg_maniskill.policy.data import ACTION_DIM, Demos
    from atg_maniskill.policy.model import DiffusionPolicy
    from atg_maniskill.policy.train import fit

    rng = np.random.default_rng(0)
    demos = Demos(
        [rng.normal(size=(100, 27)).astype(np.float32)],
        [rng.normal(size=(100, ACTION_DIM)).astype(np.float32)],
        ["button"],
        "ATG-ButtonPressing-v1",
        "synthetic",
    )
    results = {}
    for name in ("smoke", "cpu"):
        cfg = PRESETS[name]
        policy = DiffusionPolicy(cfg, 27).eval()
        obs = torch.randn(1, cfg.obs_horizon, 27)
        ms = _us_per_call(partial(policy.act, obs), 20) / 1000
        iters = 20
        start = time.perf_counter()
        fit(demos, replace(cfg, iters=iters, warmup_steps=1))
        samples_per_s = iters * cfg.batch_size / (time.perf_counter() - start)
        results[name] = {
            "inference_ms_per_chunk": ms,
            "ddim_steps": cfg.inference_steps,
            "train_samples_per_s": samples_per_s,
            "batch_size": cfg.batch_size,
        }
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("bench/results.json"))
    parser.add_argument("--only", choices=["simulation", "generation", "policy"], help="run one group of benchmarks")
    args = parser.parse_args()
    results = json.loads(args.out.read_text()) if args.only and args.out.is_file() else {}
    results["machine"] = {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()}
    if args.only in (None, "policy"):
        results["policy"] = policy_benchmarks()
    if args.only in (None, "generation"):
        results["generation"] = generation_benchmarks()
    if args.only in ("generation", "policy"):
        return _write(args.out, results)
    results |= {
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
    _write(args.out, results)


def _write(out: Path, results: dict) -> None:
    write_json(out, results, indent=2)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()

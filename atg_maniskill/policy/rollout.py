"""`atg evaluate`: roll a trained policy out in its task through ``pd_ee_pose``.

Episodes use seeds ``EVAL_SEED_OFFSET + 10_000 * seed + i``: never those of generation (S + attempt)
or of re-targeted expert demos (1 000 000 + S + j). The episode limit is twice the training data's
mean length. The policy predicts 16 steps and executes 8 (receding horizon).
"""

from __future__ import annotations

import json
import os
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import gymnasium as gym
import numpy as np
import torch
import tyro
from scipy.spatial.transform import Rotation
from tqdm import tqdm

import atg_maniskill  # noqa: F401  (registers the envs)
from atg_maniskill.demos.expert import pose_to_matrix
from atg_maniskill.policy.data import features_to_matrix, observation
from atg_maniskill.policy.train import load_checkpoint

EVAL_SEED_OFFSET = 2_000_000
HELD_OUT_MARGIN = 0.3
"""Held-out dynamics lie up to this fraction of a range's end beyond it (below the min or above the max)."""


@dataclass
class EvaluateConfig:
    """Evaluate a trained policy in its task; writes eval.json into the checkpoint folder (or --out)."""

    checkpoint: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="CKPT_DIR")]
    """Folder written by `atg train`."""
    episodes: int = 50
    seed: int = 0
    """Evaluation seed set (episode i uses 2 000 000 + 10 000 * SEED + i)."""
    obs_noise_m: float = 0.0
    """Std (m) of Gaussian noise on the observed object positions (a pose estimator's error)."""
    obs_noise_deg: float = 0.0
    """Std (deg) of the random rotation applied to the observed object orientations."""
    dynamics: Literal["nominal", "training", "held_out"] = "nominal"
    """Object friction and mass: nominal, drawn from the spec's (training) ranges, or held out --
    drawn from just outside them (up to HELD_OUT_MARGIN beyond either end), the simulation proxy
    for a real robot's unknown dynamics."""
    out: Path | None = None
    """Result JSON path (default CKPT_DIR/eval-s<SEED>.json)."""
    progress: bool = True


def _noisy(pose: np.ndarray, rng: np.random.Generator, pos_m: float, rot_deg: float) -> np.ndarray:
    if pos_m == 0 and rot_deg == 0:
        return pose
    T = pose_to_matrix(pose)
    T[:3, 3] += rng.normal(0, pos_m, 3)
    T[:3, :3] = Rotation.from_rotvec(rng.normal(0, np.deg2rad(rot_deg), 3)).as_matrix() @ T[:3, :3]
    return np.r_[T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat(scalar_first=True)]


def held_out_dynamics(spec, rng: np.random.Generator) -> dict[str, dict[str, float]]:
    """Per randomized object, friction and mass scale from outside the spec's ranges."""
    out = {}
    for name, o in spec.objects.items():
        values = {}
        for key, bounds in (("friction", o.friction), ("mass_scale", o.mass_scale)):
            if bounds:
                lo, hi = bounds
                below = lo * (1 - HELD_OUT_MARGIN * rng.uniform())
                above = hi * (1 + HELD_OUT_MARGIN * rng.uniform())
                values[key] = float(below if rng.uniform() < 0.5 else above)
        if values:
            out[name] = values
    return out


def evaluate(cfg: EvaluateConfig) -> dict:
    policy, summary = load_checkpoint(cfg.checkpoint)
    if cfg.episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {cfg.episodes}")
    from atg_maniskill.envs.spec import load_spec

    spec = load_spec(summary["task"])
    env = gym.make(summary["env_id"], control_mode="pd_ee_pose", obs_mode="state",
                   randomize_dynamics=cfg.dynamics == "training")
    u = env.unwrapped
    T_base_world = np.linalg.inv(pose_to_matrix(u.agent.robot.pose.raw_pose[0]))
    max_steps = int(2 * summary["mean_episode_length"])
    rng = np.random.default_rng([cfg.seed, 7])
    generator = torch.Generator().manual_seed(cfg.seed)
    results = []
    for i in tqdm(range(cfg.episodes), desc="evaluate", unit="episode", disable=not cfg.progress):
        seed = EVAL_SEED_OFFSET + 10_000 * cfg.seed + i
        options = dict(reconfigure=True)
        if cfg.dynamics == "held_out":
            options["dynamics"] = held_out_dynamics(spec, rng)
        env.reset(seed=seed, options=options)
        dynamics = {k: dict(v) for k, v in u.dynamics.items()}

        def observe() -> np.ndarray:
            objects = [_noisy(u.objects[n].pose.raw_pose[0].numpy(), rng, cfg.obs_noise_m, cfg.obs_noise_deg)
                       for n in summary["objects"]]
            return observation(u.agent.robot.get_qpos()[0].numpy(), u.agent.tcp_pose.raw_pose[0].numpy(), objects)

        history = deque([observe()] * policy.cfg.obs_horizon, maxlen=policy.cfg.obs_horizon)
        success_once, success, steps = False, False, 0
        while steps < max_steps:
            obs = torch.as_tensor(np.stack(history), dtype=torch.float32)[None]
            for a in policy.act(obs, generator)[0].numpy():
                T = T_base_world @ features_to_matrix(a[:9])
                action = np.r_[T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_euler("XYZ"), np.clip(a[9], -1, 1)]
                *_, info = env.step(action.astype(np.float32))
                steps += 1
                success = bool(info["success"][0])
                success_once |= success
                history.append(observe())
                if steps >= max_steps:
                    break
        results.append(dict(episode=i, seed=seed, success_once=success_once, success_at_end=success, steps=steps,
                            dynamics=dynamics))
    env.close()
    report = dict(checkpoint=str(cfg.checkpoint), task=summary["task"], dataset_hash=summary["dataset_hash"],
                  seed=cfg.seed, episodes=cfg.episodes, max_steps=max_steps, obs_noise_m=cfg.obs_noise_m,
                  obs_noise_deg=cfg.obs_noise_deg, dynamics=cfg.dynamics,
                  success_once=float(np.mean([r["success_once"] for r in results])),
                  success_at_end=float(np.mean([r["success_at_end"] for r in results])), per_episode=results)
    out = cfg.out or Path(cfg.checkpoint) / f"eval-s{cfg.seed}.json"
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(report, indent=1) + "\n")
    os.replace(tmp, out)
    return report

"""`atg evaluate`: roll a trained policy out in its task through ``pd_ee_pose``.

Episode i of seed set S resets with seed ``EVAL_SEED_OFFSET + 10_000 * S + i``: never those of
generation (S + attempt) or of re-targeted expert demos (1 000 000 + S + j). Its diffusion noise,
observation noise and held-out dynamics are drawn from that seed alone, so episodes are independent:
they run in worker processes (``atg_maniskill.process_pool``), an episode whose simulator crashes
counts as a failure (``crashed``) without ending the evaluation, and an interrupted evaluation
resumes from its finished episodes (``<out>.episodes.jsonl``). The episode limit is twice the
training data's mean length. The policy predicts 16 steps and executes 8 (receding horizon).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections import deque
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from mani_skill.utils.visualization.misc import images_to_video, put_info_on_image
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from atg_maniskill.demos.sim_state import StateReader
from atg_maniskill.envs.registration import load_envs
from atg_maniskill.files import replacing, write_json, write_text
from atg_maniskill.geometry import features_to_matrix, matrix_to_ee_pose_action, matrix_to_pose, pose_to_matrix
from atg_maniskill.inputs import cap_workers
from atg_maniskill.policy.checkpoint import WEIGHTS_FILE, load_checkpoint
from atg_maniskill.policy.config import EvaluateConfig
from atg_maniskill.policy.data import observation
from atg_maniskill.policy.phase import PhaseTracker, frame_of, one_hot, to_world_frame
from atg_maniskill.process_pool import LocalPool
from atg_maniskill.stats import wilson_interval

logger = logging.getLogger(__name__)

load_envs()  # here, so that the worker processes forked from this module's import have them

EVAL_SEED_OFFSET = 2_000_000


def episode_seed(seed: int, index: int) -> int:
    """The reset seed of evaluation episode ``index`` of seed set ``seed`` (the module docstring's rule)."""
    return EVAL_SEED_OFFSET + 10_000 * seed + index


HELD_OUT_MARGIN = 0.3
"""Held-out dynamics lie up to this fraction of a range's end beyond it (below the min or above the max)."""


def report_path(cfg: EvaluateConfig) -> Path:
    return Path(cfg.out) if cfg.out else Path(cfg.checkpoint) / f"eval-s{cfg.seed}.json"


def video_folder(cfg: EvaluateConfig) -> Path:
    out = report_path(cfg)
    return out.with_name(f"{out.stem}-videos")


def _noisy(pose: np.ndarray, rng: np.random.Generator, pos_m: float, rot_deg: float) -> np.ndarray:
    if pos_m == 0 and rot_deg == 0:
        return pose
    T = pose_to_matrix(pose)
    T[:3, 3] += rng.normal(0, pos_m, 3)
    T[:3, :3] = Rotation.from_rotvec(rng.normal(0, np.deg2rad(rot_deg), 3)).as_matrix() @ T[:3, :3]
    return matrix_to_pose(T)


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


def episode_limit(summary: dict) -> int:
    """Steps an evaluation episode may take: twice the training demos' mean length."""
    return int(2 * summary["mean_episode_length"])


class Rollout:
    """One env and the policy, in a worker process: ``run(i, seed)`` plays evaluation episode i."""

    def __init__(self, cfg: EvaluateConfig, threads: int):
        from atg_maniskill.envs.spec import load_spec

        torch.set_num_threads(threads)
        self.cfg = cfg
        self.policy, self.summary = load_checkpoint(cfg.checkpoint)
        self.spec = load_spec(self.summary["task"])
        self.env = gym.make(
            self.summary["env_id"],
            control_mode="pd_ee_pose",
            obs_mode="state",
            randomize_dynamics=cfg.dynamics == "training",
            render_mode="rgb_array" if cfg.videos else None,
        )
        self.T_base_world = np.linalg.inv(pose_to_matrix(self.env.unwrapped.agent.robot.pose.raw_pose[0]))
        self.max_steps = episode_limit(self.summary)
        source = self.policy.phase_source
        self.tracker = PhaseTracker(source, self.spec) if source is not None else None

    def run(self, index: int, seed: int) -> dict:
        cfg, u, objects = self.cfg, self.env.unwrapped, self.summary["objects"]
        rng = np.random.default_rng([seed, 7])
        generator = torch.Generator().manual_seed(seed)
        options = dict(reconfigure=True)
        if cfg.dynamics == "held_out":
            options["dynamics"] = held_out_dynamics(self.spec, rng)
        self.env.reset(seed=seed, options=options)
        dynamics = {k: dict(v) for k, v in u.dynamics.items()}

        pcfg, tracker, seen = self.policy.cfg, self.tracker, {}
        reader = StateReader(self.env) if tracker else None
        if tracker:
            tracker.reset()

        def observe() -> np.ndarray:
            """The observation without the phase cue; ``seen`` keeps the object poses it shows."""
            seen.update(
                {
                    n: _noisy(u.objects[n].pose.raw_pose[0].numpy(), rng, cfg.obs_noise_m, cfg.obs_noise_deg)
                    for n in objects
                }
            )
            return observation(
                u.agent.robot.get_qpos()[0].numpy(),
                u.agent.tcp_pose.raw_pose[0].numpy(),
                [seen[n] for n in objects],
                pcfg.tcp_in_object_frames,
            )

        def window() -> torch.Tensor:
            rows = [
                np.r_[o, one_hot(p, len(self.spec.subtasks))] if pcfg.phase_cue else o for o, p in zip(history, phases)
            ]
            return torch.as_tensor(np.stack(rows), dtype=torch.float32)[None]  # (1, obs_horizon, obs_dim)

        # history and phases: one entry per observation (obs_horizon of them), the newest last
        history = deque([observe()] * pcfg.obs_horizon, maxlen=pcfg.obs_horizon)
        phases = deque([0] * pcfg.obs_horizon, maxlen=pcfg.obs_horizon)
        success_once, success, steps, subtasks = False, False, 0, {}
        frames = [self._frame(0, False)] if index < cfg.videos else None
        while steps < self.max_steps:
            chunk = self.policy.act(window(), generator)[0].numpy()  # action_horizon actions of (10,)
            if pcfg.action_frame == "object":
                chunk = to_world_frame(chunk, frame_of(self.spec, phases[-1], seen))
            for a in chunk:
                T = self.T_base_world @ features_to_matrix(a[:9])
                gripper = float(np.clip(a[9], -1, 1))
                *_, info = self.env.step(np.r_[matrix_to_ee_pose_action(T), gripper].astype(np.float32))
                steps += 1
                success = bool(info["success"][0])
                success_once |= success
                for key in (k for k in info if k.startswith("subtask_")):
                    subtasks[key] = subtasks.get(key, False) or bool(info[key][0])
                history.append(observe())
                if tracker:
                    tracker.observe(
                        steps - 1,
                        reader.tcp_pose(),
                        gripper,
                        u.agent.robot.get_qpos()[0].numpy(),
                        _bodies(reader, seen),
                    )
                if frames is not None:
                    frames.append(self._frame(steps, success_once))
                if steps >= self.max_steps:
                    break
            if tracker:
                phases.extend(tracker.catch_up())
        record = dict(
            episode=index,
            seed=seed,
            success_once=success_once,
            success_at_end=success,
            steps=steps,
            subtask_once=subtasks,
            dynamics=dynamics,
        )
        if tracker:
            record["phase_reached"] = tracker.phase
        if frames is not None:
            record["video"] = self._write_video(frames, index, success_once)
        return record

    def _frame(self, step: int, succeeded: bool) -> np.ndarray:
        image = np.ascontiguousarray(self.env.render()[0].cpu().numpy(), dtype=np.uint8)
        return put_info_on_image(image, {"step": step, "success": succeeded})

    def _write_video(self, frames: list[np.ndarray], index: int, success: bool) -> str:
        """``episode_<i>_<outcome>.mp4`` (an earlier one of episode i replaced), written under a
        temporary name and renamed; returns its file name."""
        folder = video_folder(self.cfg)
        name = f"episode_{index:03d}_{'success' if success else 'failure'}.mp4"
        with replacing(folder / name, ".tmp.mp4") as tmp:
            images_to_video(frames, str(folder), tmp.name.removesuffix(".mp4"), fps=20, verbose=False)
            for old in folder.glob(f"episode_{index:03d}_*.mp4"):
                old.unlink()
        return name

    def close(self) -> None:
        if self.tracker:
            self.tracker.close()
        self.env.close()


def _bodies(reader: StateReader, observed: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The simulator states (13,) of the scene's bodies, the task objects at their observed poses."""
    state = reader.read()
    bodies = dict(state.get("actors", {}))
    bodies.update({n: a[:13] for n, a in state.get("articulations", {}).items()})
    return {n: np.r_[observed[n], b[7:]] if n in observed else b for n, b in bodies.items()}


def _json_line(line: str):
    """One line's JSON value, or None where the line is not JSON (torn or corrupted)."""
    try:
        return json.loads(line)
    except json.JSONDecodeError:
        return None


def subtask_rates(results: list[dict]) -> dict[str, float]:
    """Per subtask flag, the fraction of episodes in which it held at some step (a crash: never):
    where a failing policy gets to."""
    keys = sorted({k for r in results for k in r.get("subtask_once", {})})
    return {k: float(np.mean([r.get("subtask_once", {}).get(k, False) for r in results])) for k in keys}


def crashed_episode(index: int, seed: int, detail: str) -> dict:
    """The record of an episode whose worker died: a failure, marked as a crash."""
    return dict(episode=index, seed=seed, success_once=False, success_at_end=False, crashed=detail)


class EpisodeLog:
    """Finished episodes, one JSON line each after a header naming what is evaluated, so that an
    interrupted evaluation resumes. A log with another header (other settings) is started afresh; a
    damaged header or line (torn by a kill, or corrupted) is dropped with a warning, and its episodes
    run again: each depends only on its seed, so the report is the same as an undamaged run's."""

    RECORD_FIELDS = ("episode", "seed", "success_once", "success_at_end")

    def __init__(self, path: Path, header: dict):
        self.path, self.done = path, {}
        if path.is_file():
            lines = path.read_bytes().decode("utf-8", errors="replace").splitlines()
            if lines and _json_line(lines[0]) == header:
                damaged = 0
                for line in lines[1:]:
                    record = _json_line(line)
                    if (
                        not isinstance(record, dict)
                        or not all(k in record for k in self.RECORD_FIELDS)
                        or not isinstance(record["episode"], int)
                    ):
                        damaged += 1
                        continue
                    self.done[record["episode"]] = record
                if damaged > 1 or damaged == 1 and _json_line(lines[-1]) is not None:  # more than the killed write
                    logger.warning("warning: %s: dropped %d damaged line(s); their episodes run again", path, damaged)
            elif lines and _json_line(lines[0]) is None:
                logger.warning("warning: %s: its header is damaged; the evaluation starts afresh", path)
        # rewritten whole, atomically: drops a torn last line
        write_text(path, json.dumps(header) + "\n" + "".join(json.dumps(r) + "\n" for r in self.done.values()))

    def add(self, record: dict) -> None:
        self.done[record["episode"]] = record
        with self.path.open("a") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())


def episode_log_header(cfg: EvaluateConfig) -> dict:
    """What an episode log's records depend on: the weights and every setting but the episode count."""
    settings = {
        k: v
        for k, v in asdict(cfg).items()
        if k not in ("checkpoint", "episodes", "workers", "out", "videos", "progress")
    }
    weights = hashlib.sha256((Path(cfg.checkpoint) / WEIGHTS_FILE).read_bytes()).hexdigest()
    return dict(policy_sha256=weights, **settings)


def evaluate(cfg: EvaluateConfig) -> dict:
    if cfg.episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {cfg.episodes}")
    cfg = replace(cfg, workers=cap_workers("--workers", cfg.workers))
    if cfg.videos < 0:
        raise ValueError(f"--videos must be at least 0, got {cfg.videos}")
    _, summary = load_checkpoint(cfg.checkpoint)
    out = report_path(cfg)
    log = EpisodeLog(out.with_name(out.name + ".episodes.jsonl"), episode_log_header(cfg))
    # an episode finished before its video was asked for runs again to film it (it plays out the same)
    todo = [i for i in range(cfg.episodes) if i not in log.done or (i < cfg.videos and "video" not in log.done[i])]
    if todo:
        threads = max(1, torch.get_num_threads() // cfg.workers)
        pool = LocalPool(
            min(cfg.workers, len(todo)), partial(Rollout, cfg, threads), preload=__name__, on_crash=crashed_episode
        )
        try:
            for i in todo:
                pool.submit(i, episode_seed(cfg.seed, i))
            for _ in tqdm(todo, desc="evaluate", unit="episode", disable=not cfg.progress):
                log.add(pool.next_result())
        finally:
            pool.close()
    results = [log.done[i] for i in range(cfg.episodes)]
    report = dict(
        checkpoint=str(cfg.checkpoint),
        task=summary["task"],
        dataset_hash=summary["dataset_hash"],
        seed=cfg.seed,
        episodes=cfg.episodes,
        max_steps=episode_limit(summary),
        obs_noise_m=cfg.obs_noise_m,
        obs_noise_deg=cfg.obs_noise_deg,
        dynamics=cfg.dynamics,
        success_once=float(np.mean([r["success_once"] for r in results])),
        success_once_ci95=list(wilson_interval(sum(r["success_once"] for r in results), len(results))),
        success_at_end=float(np.mean([r["success_at_end"] for r in results])),
        success_at_end_ci95=list(wilson_interval(sum(r["success_at_end"] for r in results), len(results))),
        subtask_once=subtask_rates(results),
        crashed=sum("crashed" in r for r in results),
        per_episode=results,
    )
    write_json(out, report)
    log.path.unlink()
    return report

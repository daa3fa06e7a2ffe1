"""Demonstration datasets in ManiSkill's trajectory format, with our per-step extras.

``trajectory.h5``: groups ``traj_<i>`` with ManiSkill's ``actions`` (pd_joint_pos targets + gripper),
``terminated``, ``truncated``, ``success`` and ``env_states`` (so ManiSkill's replay tool, through
``atg replay``, replays them), plus ``atg/``: ``tcp_pose`` (T+1, 7) and ``tcp_cmd`` (T, 7) world-frame
p + wxyz (the commanded absolute tcp pose is the paper's action, A1), ``gripper_cmd`` (T,),
``qpos`` (T+1, 8), ``object_poses/<name>`` (T+1, 7), ``subtask_flags`` (T, K).
``trajectory.json``: ManiSkill's ``env_info`` and ``episodes`` (with ``reset_kwargs``), each episode
also carrying ``variant``, ``subtask_ends`` (ground truth, for tests only) and ``dynamics``, and our
``atg_format`` (``DATASET_FORMAT``).
Both files are written to temporary names and renamed, so a crash never leaves a half dataset.

Every episode is recorded from a rebuilt scene (``reset_for_recording``), and its ``reset_kwargs``
say so (``options.reconfigure``), so ManiSkill's replay tool resets exactly as the recording did.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from atg_maniskill.demos.expert import Recording, subtask_ends
from atg_maniskill.files import write_json
from atg_maniskill.inputs import InputError

log = logging.getLogger(__name__)


class DatasetError(InputError):
    """A dataset folder that is missing, damaged, or not one of ours."""


EPISODE_FIELDS = {"episode_id": int, "episode_seed": int, "reset_kwargs": dict}
STEP_ARRAYS = ("tcp_pose", "tcp_cmd", "gripper_cmd", "qpos", "subtask_flags")
"""Our per-step extras under ``atg/`` (with ``object_poses/<name>``)."""

RECORDED_CONTROL_MODE = "pd_joint_pos"
"""Every dataset of ours records the env actions in this mode (``atg replay`` converts to others)."""
ACTION_DIM = 7
"""Six arm joint targets and the gripper, in every control mode of the agent."""
JOINT_TARGET_MAX = 2 * np.pi + 0.1
"""rad: the UR10's joints turn +-2 pi; a recorded target beyond that is not a joint angle."""

DATASET_FORMAT = 2
"""``atg_format`` of ``trajectory.json``. 2: every episode's ``reset_kwargs`` rebuild the scene, as its
recording did. Files without it (format 1) recorded ``options`` without ``reconfigure``."""


def reset_for_recording(env, seed: int, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Reset ``env`` for an episode that will be recorded; returns the reset options to store with it.

    The reset rebuilds the scene (``reconfigure``). PhysX keeps contact state across plain resets, so an
    episode after a plain reset depends on the episodes before it in the same process, and ManiSkill's
    replay tool, which resets each episode on its own from its ``reset_kwargs``, drifts from it."""
    options = dict(options or {}, reconfigure=True)
    env.reset(seed=seed, options=dict(options))
    return options


@dataclass
class Episode:
    seed: int
    reset_options: dict[str, Any]
    variant: str
    recording: Recording
    dynamics: dict[str, dict[str, float]]
    extra: dict[str, Any] = field(default_factory=dict)
    """More json metadata for the episode (generation: attempt index, skills used, strategy)."""

    @property
    def subtask_ends(self) -> list[int]:
        return subtask_ends(np.array(self.recording.flags))


def _stack_states(states: list[dict]) -> dict[str, dict[str, np.ndarray]]:
    return {kind: {name: np.stack([s[kind][name] for s in states]) for name in states[0][kind]} for kind in states[0]}


def write_dataset(
    out_dir: Path,
    env_id: str,
    env_kwargs: dict,
    max_episode_steps: int,
    episodes: list[Episode],
    subtask_names: list[str],
) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    h5_tmp = out_dir / ".trajectory.h5.tmp"
    meta = []
    with h5py.File(h5_tmp, "w") as f:
        for i, ep in enumerate(episodes):
            rec = ep.recording
            g = f.create_group(f"traj_{i}")
            g["actions"] = np.array(rec.actions, dtype=np.float32)
            success = np.array(rec.success, dtype=bool)
            g["success"] = success
            g["terminated"] = success
            g["truncated"] = np.zeros_like(success)
            states = g.create_group("env_states")
            for kind, per_name in _stack_states(rec.states).items():
                sub = states.create_group(kind)
                for name, arr in per_name.items():
                    sub[name] = arr.astype(np.float32)
            extra = g.create_group("atg")
            extra["tcp_pose"] = np.array(rec.tcp_pose, dtype=np.float32)
            extra["tcp_cmd"] = np.array(rec.tcp_cmd, dtype=np.float32)
            extra["gripper_cmd"] = np.array(rec.gripper_cmd, dtype=np.float32)
            extra["qpos"] = np.array(rec.qpos, dtype=np.float32)
            extra["subtask_flags"] = np.array(rec.flags, dtype=bool)
            poses = extra.create_group("object_poses")
            for name, arr in rec.object_poses.items():
                poses[name] = np.array(arr, dtype=np.float32)
            meta.append(
                dict(
                    episode_id=i,
                    episode_seed=ep.seed,
                    control_mode="pd_joint_pos",
                    elapsed_steps=len(rec.actions),
                    success=bool(success.any()),
                    reset_kwargs=dict(seed=ep.seed, options=ep.reset_options),
                    variant=ep.variant,
                    subtask_ends=ep.subtask_ends,
                    dynamics=ep.dynamics,
                    **ep.extra,
                )
            )
    return publish_dataset(out_dir, h5_tmp, env_id, env_kwargs, max_episode_steps, subtask_names, meta)


def publish_dataset(
    out_dir: Path,
    h5_tmp: Path,
    env_id: str,
    env_kwargs: dict,
    max_episode_steps: int,
    subtask_names: list[str],
    episodes_meta: list[dict],
) -> Path:
    """Move a written ``h5_tmp`` into place as ``trajectory.h5`` and write the ``trajectory.json`` that
    describes its episodes (ManiSkill's format plus our ``subtasks``), each file atomically."""
    h5_path = out_dir / "trajectory.h5"
    info = dict(
        env_info=dict(env_id=env_id, env_kwargs=env_kwargs, max_episode_steps=max_episode_steps),
        atg_format=DATASET_FORMAT,
        subtasks=subtask_names,
        episodes=episodes_meta,
    )
    os.replace(h5_tmp, h5_path)
    write_json(out_dir / "trajectory.json", info)
    return h5_path

"""Policy inputs and outputs from a dataset (ours: source, expert or generated demos), the min-max
normalizer, and the training windows.

Observation per step (O = 8 + 9 + 1 + 9 * objects, + 9 * objects with ``tcp_in_object_frames``):
joint positions (8: arm + fingers), tcp pose (position + 6-D rotation), gripper opening, per task
object (spec order) its pose (position + 6-D rotation), and optionally the tcp pose in each object's
frame (MimicGen's object-centric view of the same state), and with the phase cue the subtask in
progress, one-hot (K + 1; ``policy/phase.py``). Action per step (A = 10): the commanded absolute tcp
pose (position + 6-D rotation) and the gripper command; with object-frame actions, each window's
poses are in the frame of its phase's reference object as observed at the window's last observation.
The 6-D rotation is the matrix's first two columns (Zhou et al.): continuous, unlike quaternions or
Euler angles.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.envs.spec import TaskSpec
from atg_maniskill.geometry import pose_features, pose_to_matrix, relative_features
from atg_maniskill.inputs import InputError
from atg_maniskill.policy.config import PolicyConfig
from atg_maniskill.policy.phase import PhaseSource, episode_phases, one_hot, reference_object, to_object_frame

ACTION_DIM = 10


class PolicyDataError(InputError):
    """A dataset or checkpoint the policy cannot use."""


def observation(
    qpos: np.ndarray,
    tcp_pose: np.ndarray,
    objects: list[np.ndarray],
    tcp_in_object_frames: bool = False,
    phase: np.ndarray | None = None,
) -> np.ndarray:
    """One step's observation vector (O,) from raw state: qpos (8,), tcp pose (7,), object poses (7,)
    each; with ``tcp_in_object_frames``, also the tcp pose in each object's frame (9 per object); and
    ``phase``, the phase cue (``phase.one_hot``), last."""
    qpos = np.asarray(qpos, dtype=np.float64)
    relative = [relative_features(tcp_pose, p) for p in objects] if tcp_in_object_frames else []
    cue = [] if phase is None else [phase]
    return np.concatenate(
        [qpos, pose_features(tcp_pose), [qpos[-2:].sum()], *[pose_features(p) for p in objects], *relative, *cue]
    )


@dataclass(frozen=True)
class PhaseUse:
    """What a policy takes from the phase (``policy/phase.py``), and where the phase comes from."""

    spec: TaskSpec
    source: PhaseSource
    cue: bool
    """The phase, one-hot, joins every observation step."""
    object_frame: bool
    """Actions are tcp poses in the frame of the phase's reference object."""

    @classmethod
    def for_policy(cls, spec: TaskSpec, source: PhaseSource, pcfg: PolicyConfig) -> PhaseUse:
        """The phase's uses that ``pcfg`` names."""
        return cls(spec, source, pcfg.phase_cue, pcfg.action_frame == "object")


@dataclass
class Demos:
    """Per episode: obs (T, O) -- the state before each action -- and actions (T, A)."""

    obs: list[np.ndarray]
    actions: list[np.ndarray]
    objects: list[str]
    env_id: str
    digest: str
    frames: list[np.ndarray] | None = None
    """With object-frame actions: per episode (T, 4, 4), the world pose of the reference object of
    each observation's phase."""

    @property
    def mean_length(self) -> float:
        return float(np.mean([len(a) for a in self.actions]))


def load_demos(
    folder: Path,
    objects: list[str],
    limit: int | None = None,
    tcp_in_object_frames: bool = False,
    phase: PhaseUse | None = None,
) -> Demos:
    """The first ``limit`` episodes of ``folder``'s dataset as policy arrays (``observation``'s
    features, and what ``phase`` asks for); raises ``PolicyDataError``."""
    info, episodes = read_dataset(Path(folder), body_states=phase is not None)
    episodes = episodes[:limit] if limit else episodes
    if not episodes:
        raise PolicyDataError(f"{folder}: the dataset holds no episodes")
    obs, actions, frames = [], [], []
    sandbox = phase.source.sandbox(phase.spec) if phase else None
    try:
        for ep in episodes:
            missing = [n for n in objects if n not in ep["object_poses"]]
            if missing:
                raise PolicyDataError(f"{folder}: episodes lack the poses of {', '.join(missing)}")
            T = len(ep["tcp_cmd"])
            phases = episode_phases(sandbox, ep) if sandbox else None
            cues = [one_hot(p, len(phase.spec.subtasks)) for p in phases] if phase and phase.cue else None
            obs.append(
                np.stack(
                    [
                        observation(
                            ep["qpos"][t],
                            ep["tcp_pose"][t],
                            [ep["object_poses"][n][t] for n in objects],
                            tcp_in_object_frames,
                            None if cues is None else cues[t],
                        )
                        for t in range(T)
                    ]
                ).astype(np.float32)
            )
            actions.append(
                np.concatenate([pose_features(ep["tcp_cmd"]), ep["gripper_cmd"][:, None]], axis=1).astype(np.float32)
            )
            if phase and phase.object_frame:
                poses = [ep["object_poses"][reference_object(phase.spec, p)][t] for t, p in enumerate(phases)]
                frames.append(np.stack([pose_to_matrix(p) for p in poses]))
    finally:
        if sandbox:
            sandbox.close()
    digest = hashlib.sha256((Path(folder) / "trajectory.h5").read_bytes()).hexdigest()[:16]
    return Demos(obs, actions, objects, info["env_info"]["env_id"], digest, frames or None)


MAX_GRIPPER_LEVELS = 16


def gripper_levels(demos: Demos) -> list[float] | None:
    """The distinct gripper commands of the demos (ours use a few: open, closed, a task's partial
    openings), or None where there are more than MAX_GRIPPER_LEVELS (a continuous gripper signal).

    The policy snaps its predicted command to the nearest of them (``DiffusionPolicy.act``): a
    prediction of 0.8 where the demos only ever say 1 (open) closes the fingers a little, the policy
    has never seen fingers closing while still approaching, and takes it as a grasp begun; on mouse
    placement that loop kept the policy from grasping in any of 50 episodes (docs/policy.md)."""
    levels = np.unique(np.round(np.concatenate([a[:, -1] for a in demos.actions]).astype(np.float64), 4))
    return [float(v) for v in levels] if len(levels) <= MAX_GRIPPER_LEVELS else None


class Normalizer(torch.nn.Module):
    """Min-max to [-1, 1] per dimension, fitted on the data; constant dimensions map to 0."""

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("low", torch.zeros(dim))
        self.register_buffer("high", torch.ones(dim))

    def fit(self, data: np.ndarray) -> Normalizer:
        low, high = data.min(axis=0), data.max(axis=0)
        flat = high - low < 1e-6
        low, high = np.where(flat, low - 1, low), np.where(flat, low + 1, high)
        self.low.copy_(torch.as_tensor(low)), self.high.copy_(torch.as_tensor(high))
        return self

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return 2 * (x - self.low) / (self.high - self.low) - 1

    def unnormalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x + 1) / 2 * (self.high - self.low) + self.low


def windows(demos: Demos, obs_horizon: int, pred_horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Every training sample: obs windows (N, T_obs, O) ending at step t and action windows
    (N, T_pred, A) starting at t - T_obs + 1, padded by repeating the first/last step; with
    ``demos.frames``, each action window in the frame of step t's reference object."""
    obs_w, act_w = [], []
    for e, (obs, act) in enumerate(zip(demos.obs, demos.actions)):
        T = len(act)
        start = np.arange(T)[:, None] - obs_horizon + 1
        obs_w.append(obs[np.clip(start + np.arange(obs_horizon), 0, T - 1)])
        a = act[np.clip(start + np.arange(pred_horizon), 0, T - 1)]
        act_w.append(a if demos.frames is None else to_object_frame(a, demos.frames[e][:, None]))
    return np.concatenate(obs_w), np.concatenate(act_w).astype(np.float32)

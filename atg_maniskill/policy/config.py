"""The typed settings of the policy, with no heavy imports (LeRobot's configuration/modeling split):
the recipe of each preset, and the configs of ``atg train``, ``atg evaluate`` and ``atg open-loop``,
whose ``--help`` is read without loading torch or the simulator."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro

PolicyPreset = Literal["smoke", "cpu", "paper"]
ActionFrame = Literal["world", "object"]
ACTION_FRAMES: tuple[ActionFrame, ...] = ("world", "object")
"""The keys of ``PRESETS``."""


@dataclass(frozen=True)
class PolicyConfig:
    """Horizons, network and optimisation of one preset (Chi et al.'s settings unless noted)."""

    network: str = "cpu"
    obs_horizon: int = 2
    action_horizon: int = 8
    pred_horizon: int = 16
    train_timesteps: int = 100
    inference_steps: int = 10
    """DDIM steps at inference."""
    iters: int = 3000
    batch_size: int = 256
    lr: float = 1e-4
    weight_decay: float = 1e-6
    warmup_steps: int = 500
    ema_power: float = 0.75
    tcp_in_object_frames: bool = False
    """Add the tcp pose in each object's frame to the observation (data.observation)."""
    phase_cue: bool = False
    """Add the subtask in progress, one-hot, from the task's discriminators (policy/phase.py)."""
    action_frame: str = "world"
    """world: absolute tcp poses; object: tcp poses in the frame of the reference object of the
    subtask in progress (policy/phase.py), as observed when the chunk is planned."""

    @property
    def uses_phase(self) -> bool:
        """Whether the policy needs the subtask in progress (the phase cue or object-frame actions)."""
        return self.phase_cue or self.action_frame == "object"


PRESETS: dict[PolicyPreset, PolicyConfig] = {
    "smoke": PolicyConfig(network="smoke", iters=300, batch_size=64, lr=1e-3, warmup_steps=20),
    # batch 64 and lr 1e-3: a CPU affords ~1/50 of the paper's sample budget; 8000 iterations are
    # ~24 minutes on 2 cores, and mouse placement still gained from 6000 to 8000 (docs/policy.md)
    "cpu": PolicyConfig(network="cpu", iters=8000, batch_size=64, lr=1e-3, warmup_steps=50),
    "paper": PolicyConfig(network="paper", iters=100_000, batch_size=256, warmup_steps=500),
}


def recipe(preset: PolicyPreset, **changes: Any) -> PolicyConfig:
    """The preset's settings with ``changes`` (those that are not None) in their place: what one
    training runs with, whoever asks for it (``atg train``'s flags, a harness job's params)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown policy preset {preset!r}; use one of {', '.join(PRESETS)}")
    unknown = set(changes) - {f.name for f in fields(PolicyConfig)}
    if unknown:
        raise ValueError(f"unknown policy settings {', '.join(sorted(unknown))}")
    return replace(PRESETS[preset], **{k: v for k, v in changes.items() if v is not None})


@dataclass
class TrainConfig:
    """Train a Diffusion Policy (DDPM, conditional 1-D U-Net) on a dataset folder."""

    dataset: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="DATASET_DIR")]
    """Folder with trajectory.h5 + trajectory.json (source, expert or generated demos)."""
    out: Path
    """Checkpoint folder (policy.safetensors + config.json)."""
    preset: PolicyPreset = "cpu"
    """Network size and schedule: smoke (seconds), cpu (minutes on 2 cores), paper (GPU). The harness's
    `cpu` recipe trains this `cpu` preset with --iters 20000 --phase-cue --action-frame object
    (docs/policy.md)."""
    demos: int | None = None
    """Use only the first N episodes."""
    seed: int = 0
    iters: int | None = None
    """Override the preset's iteration count."""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    progress: bool = True
    checkpoint_every: int = 500
    """Save the training state (``train_state.*``: weights, optimizer, EMA, schedule, random
    generators) every this many iterations, for --resume; 0: never."""
    resume: bool = False
    """Go on from OUT's training state (same dataset and settings); the result equals an
    uninterrupted run's, bit for bit on the same device."""
    log: bool = True
    """Write TensorBoard event files (loss, learning rate) into OUT: ``tensorboard --logdir OUT``."""
    tcp_in_object_frames: bool = False
    """Add the tcp pose in each object's frame to the observation (every preset leaves it off)."""
    phase_cue: bool = False
    """Add the subtask in progress (one-hot), computed from the task's discriminators on the observed
    state as generation checks subtasks; needs --skills."""
    action_frame: ActionFrame | None = None
    """Predict tcp poses in the world frame, or in the frame of the subtask in progress' reference
    object (needs --skills); default: the preset's (world)."""
    skills: Path | None = None
    """The skill library whose discriminators give the subtask in progress (--phase-cue, --action-frame
    object): the one the dataset was generated from."""
    snapshot_every: int = 0
    """Also save the EMA policy every this many iterations as OUT/snapshots/<iteration>/, a
    checkpoint `atg evaluate` takes (for learning curves); 0: never."""
    eval_episodes: int = 0
    """Evaluate each snapshot on this many episodes (`atg evaluate`, seed 0) and log its success to
    TensorBoard (``eval/success_once``); the time it takes is not counted as training time."""
    eval_workers: int = 1
    """Worker processes of those evaluations."""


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
    workers: int = 1
    """Episodes run at once, each worker process with its own env (and its share of torch threads)."""
    out: Path | None = None
    """Result JSON path (default CKPT_DIR/eval-s<SEED>.json)."""
    videos: int = 0
    """Save the first K episodes as MP4s beside the report (<report name>-videos/episode_<i>_<success|failure>.mp4),
    each frame labelled with the step and whether the task has succeeded."""
    progress: bool = True


@dataclass
class OpenLoopConfig:
    """Open-loop action error of a trained policy on a dataset; writes a JSON report."""

    checkpoint: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="CKPT_DIR")]
    """Folder written by `atg train`."""
    dataset: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="DATASET_DIR")]
    """Demos to compare with: the training dataset (fit) or another one (generalization)."""
    episodes: int | None = None
    """Use the dataset's first N episodes (default: all)."""
    stride: int | None = None
    """Compare a chunk every this many steps (default: the policy's action horizon, as rollouts replan)."""
    draws: int = 4
    """Diffusion-noise draws per window."""
    seed: int = 0
    out: Path | None = None
    """Report path (default CKPT_DIR/open-loop-<dataset folder name>.json)."""


@dataclass
class ConvertCheckpointConfig:
    """Convert an earlier version's pickle checkpoint (policy.pt) to safetensors + JSON."""

    checkpoint: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="CKPT_DIR")]
    """Checkpoint folder holding policy.pt."""
    trust: bool = False
    """You trust where the file came from (it is read with torch's restricted unpickler even so)."""

"""The typed settings of the demo commands (``atg demos``, ``atg import-demos``, ``atg export``), with
no heavy imports, so that their ``--help`` does not load the simulator."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal, get_args

import tyro

ExportFormat = Literal["robomimic", "lerobot"]
"""Dataset layouts ``atg export`` writes (``demos/export.py``)."""
EXPORT_FORMATS: tuple[ExportFormat, ...] = get_args(ExportFormat)


@dataclass
class DemosConfig:
    """Record expert demonstrations: the task's source demos, or --num re-targeted ones."""

    task: Annotated[str, tyro.conf.Positional, tyro.conf.arg(metavar="TASK")]
    """Task name (a file stem in tasks/)."""
    out: Path | None = None
    """Output folder (default runs/<task>/source, or runs/<task>/expert-n<N>-s<S>)."""
    num: int | None = None
    """Re-target the expert to N random layouts instead."""
    seed: int = 0
    """First seed of the random layouts, or of the teleop style's draws."""
    style: Literal["scripted", "teleop", "paper"] = "scripted"
    """Source demos: scripted (min-jerk moves), teleop (uneven speed, hesitations, 1 mm tremor,
    approaches from different sides; docs/architecture.md), or paper (the spec's paper_source_demos,
    with the paper's diversity: e.g. mouse grasps of which one passes near a singularity)."""
    dynamics: bool = False
    """Randomize friction and mass per episode."""


@dataclass
class ImportDemosConfig:
    """Import real-robot teleoperation logs (NPZ/CSV) by replaying them in the twin."""

    files: Annotated[tuple[Path, ...], tyro.conf.Positional, tyro.conf.arg(metavar="FILE")]
    """Teleoperation logs (.npz or .csv; format in docs/teleop_logs.md)."""
    task: str
    """Task name (a file stem in tasks/)."""
    out: Path | None = None
    """Output folder (default runs/<task>/imported)."""


@dataclass
class ExportConfig:
    """Export a dataset for another library's loaders (robomimic's HDF5 layout, or a LeRobot v3.0 dataset)."""

    dataset: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="DATASET_DIR")]
    """Dataset folder (trajectory.h5 + trajectory.json from atg demos, generate or import-demos)."""
    to: ExportFormat
    """robomimic: data/demo_<i> with obs, next_obs, actions, rewards, dones; lerobot: LeRobot's v3.0
    layout (meta/, data/, videos/), states, object poses, the tcp action and the env action (docs/envs.md)."""
    out: Path
    """Output folder (robomimic: gets dataset.hdf5; lerobot: becomes the dataset's root)."""
    video: bool = False
    """lerobot: render the global camera at every frame (from the recorded env states) as a video feature."""
    camera: Literal["maniskill", "paper"] = "maniskill"
    """lerobot --video: the global camera, ManiSkill's 128 x 128 or the paper's 640 x 480."""

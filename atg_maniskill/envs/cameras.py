"""The table-top envs' cameras: the global camera (the policy's and the decomposition prompt's view)
at a named size, and the human render camera (videos)."""

from __future__ import annotations

import numpy as np
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils

D435I_FOVY = 2 * np.arctan(np.tan(np.deg2rad(69.0) / 2) * 480 / 640)
"""Vertical field of view giving a RealSense D435i's ~69 deg horizontal view at 640x480."""
CAMERAS: dict[str, tuple[int, int, float]] = {
    "maniskill": (128, 128, np.pi / 2),
    "paper": (640, 480, float(D435I_FOVY)),
}
"""The global camera's (width, height, vertical fov) by name: ManiSkill's small default, which batched
RL expects, and the paper's RealSense D435i (the scene image the decomposition prompt sends)."""


def check_camera(name: str) -> str:
    if name not in CAMERAS:
        raise ValueError(f"unknown camera {name!r}; choose from {', '.join(CAMERAS)}")
    return name


def global_camera(name: str) -> CameraConfig:
    """The global camera, looking down at the table from behind the robot's base."""
    width, height, fov = CAMERAS[name]
    pose = sapien_utils.look_at(eye=[0.45, 0.0, 0.85], target=[-0.15, 0.0, 0.0])
    return CameraConfig("global_camera", pose, width=width, height=height, fov=fov, near=0.05, far=5.0)


def render_camera() -> CameraConfig:
    pose = sapien_utils.look_at(eye=[0.3, -0.7, 0.6], target=[-0.15, 0.0, 0.1])
    return CameraConfig("render_camera", pose, width=640, height=480, fov=1.0, near=0.05, far=10.0)

"""The shared table-top scene: a bench table with the UR10 bolted to its back edge."""

from __future__ import annotations

from typing import Any

import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.pose import Pose
from mani_skill.utils.structs.types import SimConfig

from atg_maniskill.agents import UR10Robotiq

TABLE_SIZE = (1.8, 1.2, 0.05)  # x, y, thickness (m); the top is the plane z = 0
TABLE_HEIGHT = 0.75
ROBOT_MOUNT = sapien.Pose(p=[-0.75, 0.0, 0.0])
"""Robot base on the table top, 15 cm from its back edge, facing +x. Task objects sit around the world
origin (x in [-0.3, 0.15]), i.e. 0.45-0.9 m in front of the base: inside the UR10's 1.3 m reach, in
the part of the workspace where the tool can point down without nearing the elbow or wrist
singularities (checked by the reachability tests)."""

D435I_FOVY = 2 * np.arctan(np.tan(np.deg2rad(69.0) / 2) * 480 / 640)
"""Vertical field of view giving a RealSense D435i's ~69 deg horizontal view at 640x480."""


class TableTopEnv(BaseEnv):
    """Base of every task: the table, the mounted ``ur10_robotiq`` and the cameras.

    Subclasses build their objects in ``_load_objects``, place them in ``_initialize_objects`` and
    name them in ``task_objects`` so that observations carry their poses.
    """

    SUPPORTED_ROBOTS = ["ur10_robotiq"]
    SUPPORTED_REWARD_MODES = ["normalized_dense", "dense", "sparse", "none"]
    agent: UR10Robotiq

    def __init__(self, *args, robot_uids: str = "ur10_robotiq", robot_init_qpos_noise: float = 0.0, **kwargs):
        self.robot_init_qpos_noise = robot_init_qpos_noise
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    @property
    def _default_sim_config(self) -> SimConfig:
        return SimConfig(sim_freq=100, control_freq=20)

    @property
    def _default_sensor_configs(self) -> list[CameraConfig]:
        pose = sapien_utils.look_at(eye=[0.55, 0.0, 0.75], target=[-0.1, 0.0, 0.0])
        return [CameraConfig("global_camera", pose, width=640, height=480, fov=D435I_FOVY, near=0.05, far=5.0)]

    @property
    def _default_human_render_camera_configs(self) -> CameraConfig:
        pose = sapien_utils.look_at(eye=[0.9, -1.1, 0.9], target=[-0.3, 0.0, 0.1])
        return CameraConfig("render_camera", pose, width=640, height=480, fov=1.0, near=0.05, far=10.0)

    def _load_agent(self, options: dict):
        super()._load_agent(options, ROBOT_MOUNT)

    def _load_scene(self, options: dict):
        builder = self.scene.create_actor_builder()
        half = np.array(TABLE_SIZE) / 2
        top = sapien.Pose(p=[0.0, 0.0, -half[2]])
        builder.add_box_collision(top, half)
        builder.add_box_visual(top, half, material=sapien.render.RenderMaterial(base_color=[0.72, 0.6, 0.45, 1]))
        for sx in (-1, 1):
            for sy in (-1, 1):
                leg = sapien.Pose(p=[sx * (half[0] - 0.05), sy * (half[1] - 0.05), -TABLE_HEIGHT / 2])
                builder.add_box_visual(leg, [0.03, 0.03, TABLE_HEIGHT / 2 - half[2]])
        builder.initial_pose = sapien.Pose()
        self.table = builder.build_kinematic(name="table")
        ground = self.scene.create_actor_builder()
        ground.add_plane_collision(sapien.Pose(p=[0, 0, -TABLE_HEIGHT], q=[0.7071068, 0, -0.7071068, 0]))
        ground.add_plane_visual(
            sapien.Pose(p=[0, 0, -TABLE_HEIGHT], q=[0.7071068, 0, -0.7071068, 0]), [10, 10, 10],
            material=sapien.render.RenderMaterial(base_color=[0.35, 0.35, 0.38, 1]),
        )
        ground.initial_pose = sapien.Pose()
        self.ground = ground.build_static(name="ground")
        self._load_objects(options)

    def _load_objects(self, options: dict) -> None:
        """Build the task's actors and articulations (none on the empty table)."""

    @property
    def task_objects(self) -> dict[str, Any]:
        """Name -> actor or articulation whose pose is part of the observation."""
        return {}

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            b = len(env_idx)
            qpos = torch.tensor(self.agent.keyframes["rest"].qpos, dtype=torch.float32).repeat(b, 1)
            if self.robot_init_qpos_noise > 0:
                noise = torch.randn((b, 6)) * self.robot_init_qpos_noise
                qpos[:, :6] += noise
            self.agent.reset(qpos)
            self.agent.robot.set_pose(Pose.create_from_pq(p=ROBOT_MOUNT.p, q=ROBOT_MOUNT.q))
            self._initialize_objects(env_idx, options)

    def _initialize_objects(self, env_idx: torch.Tensor, options: dict) -> None:
        """Place the task's objects for the envs in ``env_idx``."""

    def _get_obs_extra(self, info: dict):
        obs = dict(
            tcp_pose=self.agent.tcp_pose.raw_pose,
            gripper_opening=self.agent.gripper_opening[:, None],
        )
        for name, obj in self.task_objects.items():
            obs[f"{name}_pose"] = obj.pose.raw_pose
        return obs

    def evaluate(self) -> dict[str, torch.Tensor]:
        return dict(success=torch.zeros(self.num_envs, dtype=torch.bool, device=self.device))

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        return info["success"].float()

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        return self.compute_dense_reward(obs, action, info)


@register_env("ATG-EmptyTable-v1", max_episode_steps=200)
class EmptyTableEnv(TableTopEnv):
    """**Task Description:** none; the robot on the bare table, for benchmarks and controller checks.

    **Randomizations:** the robot's initial joint positions, by ``robot_init_qpos_noise`` (rad).

    **Success Conditions:** never (there is no task).
    """

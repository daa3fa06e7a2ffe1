"""The ``ur10_robotiq`` agent: a UR10 (CB3) arm with a Robotiq 2F-85-sized parallel gripper."""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.agents.base_agent import BaseAgent, Keyframe
from mani_skill.agents.controllers import (
    PDEEPoseControllerConfig,
    PDJointPosControllerConfig,
    PDJointPosMimicControllerConfig,
    deepcopy_dict,
)
from mani_skill.agents.registration import register_agent
from mani_skill.utils import common, sapien_utils
from mani_skill.utils.structs.actor import Actor

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.assets import ASSET_DIR

URDF_PATH = ASSET_DIR / "robots" / "ur10_robotiq" / "ur10_robotiq.urdf"

REST_QPOS = np.array([2.8648, -1.7402, 1.904, -1.7346, -1.5708, -0.2768])
"""Arm at rest (elbow up): tool pointing down, tcp about 0.6 m in front of the base (+x), 0.4 m above it."""


@register_agent()
class UR10Robotiq(BaseAgent):
    """UR10 arm (published DH kinematics, masses, joint and speed limits) with a parallel gripper.

    Gripper action: one value, ``+1`` fully open (85 mm between the pads), ``-1`` closed with grip
    force (the target lies 5 mm past contact). ``pd_ee_pose`` takes the absolute tcp pose in the
    robot base frame: ``xyz`` and intrinsic ``XYZ`` Euler angles, then the gripper value.
    """

    uid = "ur10_robotiq"
    urdf_path = str(URDF_PATH)
    urdf_config = dict(
        _materials=dict(pad=dict(static_friction=2.0, dynamic_friction=2.0, restitution=0.0)),
        link=dict(
            left_finger=dict(material="pad", patch_radius=0.05, min_patch_radius=0.05),
            right_finger=dict(material="pad", patch_radius=0.05, min_patch_radius=0.05),
        ),
    )
    disable_self_collisions = True  # the primitive link bodies overlap at the joints by design
    keyframes = dict(rest=Keyframe(qpos=np.r_[REST_QPOS, 0.0425, 0.0425], pose=sapien.Pose()))

    arm_joint_names = list(kin.JOINT_NAMES)
    gripper_joint_names = ["left_finger_joint", "right_finger_joint"]
    ee_link_name = "tcp"

    arm_stiffness = 2e4
    arm_damping = 2e3
    arm_force_limit = [330.0, 330.0, 150.0, 54.0, 54.0, 54.0]
    gripper_stiffness = 2e3
    gripper_damping = 1e2
    gripper_force_limit = 140.0  # N per finger; the Robotiq 2F-85 grips with 20-235 N

    @property
    def _controller_configs(self):
        arm = dict(
            joint_names=self.arm_joint_names,
            stiffness=self.arm_stiffness,
            damping=self.arm_damping,
            force_limit=self.arm_force_limit,
        )
        arm_pd_joint_pos = PDJointPosControllerConfig(lower=None, upper=None, normalize_action=False, **arm)
        arm_pd_joint_delta_pos = PDJointPosControllerConfig(lower=-0.1, upper=0.1, use_delta=True, **arm)
        ee = dict(ee_link=self.ee_link_name, urdf_path=self.urdf_path, **arm)
        arm_pd_ee_pose = PDEEPoseControllerConfig(
            pos_lower=-2.0,
            pos_upper=2.0,
            rot_lower=-np.pi,
            rot_upper=np.pi,
            use_delta=False,
            normalize_action=False,
            **ee,
        )
        arm_pd_ee_delta_pose = PDEEPoseControllerConfig(
            pos_lower=-0.1, pos_upper=0.1, rot_lower=-0.1, rot_upper=0.1, **ee
        )
        gripper = PDJointPosMimicControllerConfig(
            self.gripper_joint_names,
            lower=-0.005,
            upper=0.0425,
            stiffness=self.gripper_stiffness,
            damping=self.gripper_damping,
            force_limit=self.gripper_force_limit,
            mimic={"right_finger_joint": {"joint": "left_finger_joint"}},
        )
        configs = dict(  # the first is the default: a delta mode, as in ManiSkill's agents
            pd_joint_delta_pos=dict(arm=arm_pd_joint_delta_pos, gripper=gripper),
            pd_joint_pos=dict(arm=arm_pd_joint_pos, gripper=gripper),
            pd_ee_pose=dict(arm=arm_pd_ee_pose, gripper=gripper),
            pd_ee_delta_pose=dict(arm=arm_pd_ee_delta_pose, gripper=gripper),
        )
        return deepcopy_dict(configs)

    def _after_init(self):
        links = self.robot.get_links()
        self.finger1_link = sapien_utils.get_obj_by_name(links, "left_finger")
        self.finger2_link = sapien_utils.get_obj_by_name(links, "right_finger")
        self.tcp = sapien_utils.get_obj_by_name(links, self.ee_link_name)

    @property
    def tcp_pose(self):
        """Tcp pose in the world frame (batched ``Pose``)."""
        return self.tcp.pose

    @property
    def gripper_opening(self) -> torch.Tensor:
        """Distance between the pads (m): (num_envs,)."""
        return self.robot.get_qpos()[:, -2:].sum(dim=1)

    def is_grasping(self, object: Actor, min_force: float = 0.5, max_angle: float = 85.0, contact_force=None):
        """Both pads push on ``object`` with at least ``min_force`` N, within ``max_angle`` degrees of
        the closing direction: (num_envs,) bool. ``contact_force(a, b) -> (num_envs, 3)`` defaults to
        the scene's pairwise query (envs pass their per-step contact cache)."""
        contact_force = contact_force or self.scene.get_pairwise_contact_forces
        forces = [contact_force(link, object) for link in (self.finger1_link, self.finger2_link)]
        pushing = [torch.linalg.norm(f, axis=1) >= min_force for f in forces]
        if not (pushing[0] & pushing[1]).any():  # the common case: skip the pose maths
            return pushing[0] & pushing[1]
        flags = []
        for link, sign, f, push in zip((self.finger1_link, self.finger2_link), (1.0, -1.0), forces, pushing):
            opening = sign * link.pose.to_transformation_matrix()[..., :3, 1]
            flags.append(push & (torch.rad2deg(common.compute_angle_between(opening, f)) <= max_angle))
        return flags[0] & flags[1]

    def is_static(self, threshold: float = 0.2):
        """Every arm joint moves slower than ``threshold`` rad/s: (num_envs,) bool."""
        qvel = self.robot.get_qvel()[..., :-2]
        return torch.max(torch.abs(qvel), 1)[0] <= threshold

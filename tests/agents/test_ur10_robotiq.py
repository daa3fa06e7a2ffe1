"""The simulated ur10_robotiq agent against our kinematics, its controllers and its gripper."""

import numpy as np
import pytest
import sapien
import torch
from mani_skill.utils.registration import register_env
from scipy.spatial.transform import Rotation

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.agents.ur10_robotiq import REST_QPOS
from atg_maniskill.envs.table_top import TableTopEnv
from tests.conftest import base_T_tcp, move_tcp, pose_matrix, rotation_error

BOX_HALF = 0.025
BOX_MASS = 0.2


@register_env("ATG-TestGraspBox-v1", max_episode_steps=500)
class GraspBoxEnv(TableTopEnv):
    """A 0.2 kg, 5 cm box 0.6 m in front of the robot, for the gripper test."""

    def _load_objects(self, options):
        builder = self.scene.create_actor_builder()
        density = BOX_MASS / (2 * BOX_HALF) ** 3
        builder.add_box_collision(half_size=[BOX_HALF] * 3, density=density)
        builder.add_box_visual(half_size=[BOX_HALF] * 3)
        builder.initial_pose = sapien.Pose(p=[-0.15, 0.0, BOX_HALF])
        self.box = builder.build(name="box")

    @property
    def task_objects(self):
        return {"box": self.box}

    def _initialize_objects(self, env_idx, options):
        self.box.set_pose(sapien.Pose(p=[-0.15, 0.0, BOX_HALF]))


def test_fk_matches_the_simulated_tcp(make_env):
    env = make_env()
    env.reset(seed=0)
    robot = env.unwrapped.agent.robot
    rng = np.random.default_rng(7)
    for _ in range(120):
        q = rng.uniform(kin.JOINT_LOWER, kin.JOINT_UPPER).astype(np.float32)
        robot.set_qpos(torch.tensor(np.r_[q, 0.02, 0.02])[None])
        T_sim = base_T_tcp(env)
        T_fk = kin.fk(q.astype(np.float64))
        assert np.linalg.norm(T_sim[:3, 3] - T_fk[:3, 3]) <= 1e-5
        assert rotation_error(T_sim[:3, :3], T_fk[:3, :3]) <= 1e-4


def test_agent_metadata(make_env):
    env = make_env()
    env.reset(seed=0)
    agent = env.unwrapped.agent
    assert agent.uid == "ur10_robotiq"
    assert set(agent.supported_control_modes) >= {
        "pd_joint_pos",
        "pd_joint_delta_pos",
        "pd_ee_pose",
        "pd_ee_delta_pose",
    }
    np.testing.assert_allclose(agent.robot.get_qpos()[0, :6].numpy(), REST_QPOS, atol=1e-6)
    limits = agent.robot.get_qlimits()[0].numpy()
    np.testing.assert_allclose(limits[:6, 1], kin.JOINT_UPPER, atol=1e-6)
    np.testing.assert_allclose(limits[2], [-np.pi, np.pi], atol=1e-6)
    assert agent.gripper_opening.item() == pytest.approx(0.085, abs=1e-4)
    mass = sum(link.mass.item() for link in agent.robot.get_links())
    assert 33.0 < mass < 35.0  # 33.6 kg UR10 + 0.9 kg gripper
    assert bool(agent.is_static(0.01).item())


@pytest.mark.parametrize("goal_offset", [(0.0, 0.0, 0.0), (0.1, -0.2, -0.15), (-0.15, 0.25, 0.1)])
def test_pd_ee_pose_reaches_commanded_pose(make_env, goal_offset):
    env = make_env(control_mode="pd_ee_pose")
    env.reset(seed=0)
    T_goal = kin.fk(REST_QPOS)
    T_goal[:3, 3] += goal_offset
    T_goal[:3, :3] = T_goal[:3, :3] @ Rotation.from_euler("xyz", [0.2, -0.15, 0.4]).as_matrix()
    action = np.r_[T_goal[:3, 3], Rotation.from_matrix(T_goal[:3, :3]).as_euler("XYZ"), 1.0]
    for _ in range(60):
        env.step(action.astype(np.float32))
    T = base_T_tcp(env)
    assert np.linalg.norm(T[:3, 3] - T_goal[:3, 3]) <= 0.005
    assert np.degrees(rotation_error(T[:3, :3], T_goal[:3, :3])) <= 2.0


def test_gripper_lifts_and_holds_a_200g_box(make_env):
    env = make_env("ATG-TestGraspBox-v1", control_mode="pd_joint_pos")
    env.reset(seed=0)
    unwrapped = env.unwrapped
    assert unwrapped.box.mass.item() == pytest.approx(BOX_MASS, rel=1e-3)
    T_base_world = np.linalg.inv(pose_matrix(unwrapped.agent.robot.pose))
    box_in_base = T_base_world @ pose_matrix(unwrapped.box.pose)
    above = kin.fk(REST_QPOS)
    above[:3, 3] = box_in_base[:3, 3] + [0, 0, 0.12]
    grasp = above.copy()
    grasp[:3, 3] = box_in_base[:3, 3]
    move_tcp(env, above, 30, gripper=1.0)
    move_tcp(env, grasp, 30, gripper=1.0)
    for _ in range(15):
        move_tcp(env, grasp, 1, gripper=-1.0)
    assert bool(unwrapped.agent.is_grasping(unwrapped.box).item())
    lifted = grasp.copy()
    lifted[:3, 3] += [0, 0, 0.2]
    move_tcp(env, lifted, 40, gripper=-1.0)
    box_in_tcp_start = np.linalg.inv(pose_matrix(unwrapped.agent.tcp_pose)) @ pose_matrix(unwrapped.box.pose)
    for _ in range(40):  # 2 s at 20 Hz
        move_tcp(env, lifted, 1, gripper=-1.0)
    box_in_tcp_end = np.linalg.inv(pose_matrix(unwrapped.agent.tcp_pose)) @ pose_matrix(unwrapped.box.pose)
    assert unwrapped.box.pose.p[0, 2].item() > BOX_HALF + 0.15
    assert np.linalg.norm(box_in_tcp_end[:3, 3] - box_in_tcp_start[:3, 3]) <= 0.005
    assert bool(unwrapped.agent.is_grasping(unwrapped.box).item())
    for _ in range(10):
        move_tcp(env, lifted, 1, gripper=1.0)
    assert not bool(unwrapped.agent.is_grasping(unwrapped.box).item())

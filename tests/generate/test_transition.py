"""Transitions: a straight tcp line with slerp, timed by ruckig within the joint limits."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.demos.expert import ExecutionFailure
from atg_maniskill.generate.transition import CLEARANCE_Z, plan_transition
from tests.generate.test_selection import DOWN, Q_NOW, T_BASE_WORLD, T_W_TCP, pose

DT = 0.05
GOAL = pose([-0.1, 0.25, 0.25], DOWN * Rotation.from_euler("z", 60, degrees=True))


def joint_path(poses: np.ndarray) -> np.ndarray:
    q, out = Q_NOW, [Q_NOW]
    for T in poses:
        q = kin.ik(T_BASE_WORLD @ T, q_seed=q)[0]
        out.append(q)
    return np.array(out)


@pytest.mark.parametrize("speed_scale", [1.0, 0.5])
def test_transition_follows_the_line_and_keeps_to_the_joint_limits(speed_scale):
    poses = plan_transition(T_W_TCP, GOAL, Q_NOW, T_BASE_WORLD, DT, speed_scale)
    np.testing.assert_allclose(poses[-1], GOAL, atol=1e-12)
    p0, p1 = T_W_TCP[:3, 3], GOAL[:3, 3]
    s = (poses[:, :3, 3] - p0) @ (p1 - p0) / np.dot(p1 - p0, p1 - p0)
    np.testing.assert_allclose(poses[:, :3, 3], p0 + s[:, None] * (p1 - p0), atol=1e-9)  # on the line
    assert np.all(np.diff(s) >= -1e-12) and s[0] > 0  # monotone, starts after the current pose
    qdot = np.diff(joint_path(poses), axis=0) / DT
    assert np.all(np.abs(qdot) <= kin.VELOCITY_LIMIT * speed_scale * 1.1)
    qddot = np.diff(qdot, axis=0) / DT
    assert np.all(np.abs(qddot) <= kin.ACCELERATION_LIMIT * speed_scale**2 * 1.5)
    # at rest at both ends: the first and last steps are small
    assert np.abs(qdot[0]).max() < 0.2 * np.abs(qdot).max() and np.abs(qdot[-1]).max() < 0.2 * np.abs(qdot).max()


def test_slower_limits_take_longer_and_no_motion_takes_no_steps():
    fast = plan_transition(T_W_TCP, GOAL, Q_NOW, T_BASE_WORLD, DT, 1.0)
    slow = plan_transition(T_W_TCP, GOAL, Q_NOW, T_BASE_WORLD, DT, 0.5)
    assert len(slow) > 1.5 * len(fast)
    assert len(plan_transition(T_W_TCP, T_W_TCP, Q_NOW, T_BASE_WORLD, DT)) == 0


def test_a_line_out_of_reach_fails_as_ik():
    far = pose([1.5, 0.0, 0.3])
    with pytest.raises(ExecutionFailure) as failure:
        plan_transition(T_W_TCP, far, Q_NOW, T_BASE_WORLD, DT)
    assert failure.value.reason == "ik"


def test_a_low_start_retreats_straight_up_before_its_line():
    low = pose([-0.25, 0.1, 0.04])
    q_low = kin.ik(T_BASE_WORLD @ low, q_seed=Q_NOW)[0]
    goal = pose([-0.1, 0.25, 0.12])
    poses = plan_transition(low, goal, q_low, T_BASE_WORLD, DT)
    z = poses[:, 2, 3]
    rising = poses[: int(np.argmax(z >= CLEARANCE_Z - 1e-9)) + 1]
    np.testing.assert_allclose(rising[:, :2, 3], np.tile(low[:2, 3], (len(rising), 1)), atol=1e-12)
    np.testing.assert_allclose(rising[:, :3, :3], np.tile(low[:3, :3], (len(rising), 1, 1)), atol=1e-9)
    assert z.max() == pytest.approx(CLEARANCE_Z) and np.allclose(poses[-1], goal)

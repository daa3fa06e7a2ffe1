"""The pose maths every module shares: batches equal their rows, and each conversion inverts its pair."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from atg_maniskill import geometry as g


@pytest.fixture
def poses():
    rng = np.random.default_rng(0)
    return np.c_[rng.normal(size=(64, 3)), Rotation.random(64, random_state=1).as_quat(scalar_first=True)]


def test_a_batch_gives_the_numbers_of_its_rows(poses):
    batch = g.pose_to_matrix(poses)
    assert batch.shape == (64, 4, 4)
    assert all(np.array_equal(batch[i], g.pose_to_matrix(poses[i])) for i in range(64))
    features = g.pose_features(poses)
    assert all(np.array_equal(features[i], g.pose_features(poses[i])) for i in range(64))
    frames = g.features_to_matrix(features)
    assert all(np.array_equal(frames[i], g.features_to_matrix(features[i])) for i in range(64))


def test_conversions_invert_each_other(poses):
    for pose in poses[:16]:
        T = g.pose_to_matrix(pose)
        back = g.matrix_to_pose(T)
        q = back[3:] * np.sign(back[3] * pose[3])  # q and -q are one rotation
        np.testing.assert_allclose(np.r_[back[:3], q], pose, atol=1e-12)
        np.testing.assert_allclose(g.matrix_to_pose_float32(T)[:3], pose[:3], atol=1e-6)
        np.testing.assert_allclose(g.features_to_matrix(g.pose_features(pose)), T, atol=1e-12)
        np.testing.assert_allclose(T @ g.pose_to_matrix(np.r_[0, 0, 0, 1, 0, 0, 0]), T)


def test_six_d_rotation_is_orthonormalized():
    R = g.rotation_from_6d(np.array([2.0, 0.1, 0, 0.3, 1.0, 0]))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 0], [2.0, 0.1, 0] / np.linalg.norm([2.0, 0.1, 0]))


def test_angles_and_euler_layouts():
    Rz = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    assert g.rotation_angle(np.eye(3), Rz) == pytest.approx(np.radians(30))
    T = g.xyz_rpy_to_matrix([0.1, 0.2, 0.3], [0, 0, 30])
    np.testing.assert_allclose(T[:3, :3], Rz, atol=1e-12)
    np.testing.assert_allclose(g.matrix_to_ee_pose_action(T), [0.1, 0.2, 0.3, 0, 0, np.radians(30)], atol=1e-12)


def test_relative_features_express_a_pose_in_another_frame():
    frame = np.r_[1.0, 0, 0, np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]  # 90 deg about z at x = 1
    pose = np.r_[1.0, 1.0, 0.5, 1, 0, 0, 0]
    np.testing.assert_allclose(g.relative_features(pose, frame), [1, 0, 0.5, 0, -1, 0, 1, 0, 0], atol=1e-12)

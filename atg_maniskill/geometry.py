"""Pose maths, written once. A pose is (7,) position + wxyz quaternion (SAPIEN's and ManiSkill's
layout); a frame is a (4, 4) homogeneous matrix; a pose's features are (9,) position + the rotation
matrix's first two columns, the continuous 6-D rotation of Zhou et al. that the policy reads and
writes. Every function takes one pose or a batch with leading axes, and gives the same numbers for a
batch as for its rows one by one."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def pose_to_matrix(pose: np.ndarray) -> np.ndarray:
    """(..., 7) p + wxyz -> (..., 4, 4)."""
    pose = np.asarray(pose, dtype=np.float64)
    T = np.zeros((*pose.shape[:-1], 4, 4))
    T[..., :3, :3] = (
        Rotation.from_quat(pose.reshape(-1, 7)[:, 3:7], scalar_first=True).as_matrix().reshape(*pose.shape[:-1], 3, 3)
    )
    T[..., :3, 3] = pose[..., :3]
    T[..., 3, 3] = 1.0
    return T


def matrix_to_pose(T: np.ndarray) -> np.ndarray:
    """(4, 4) -> (7,) p + wxyz, in float64."""
    return np.r_[T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat(scalar_first=True)]


def matrix_to_pose_float32(T: np.ndarray) -> np.ndarray:
    """(4, 4) -> (7,) p + wxyz by SAPIEN's own conversion at float32, as the recorded tcp commands
    (``tcp_cmd``) of every dataset have been computed; it runs every control step."""
    import sapien

    pose = sapien.Pose(np.asarray(T, dtype=np.float32))
    return np.r_[pose.p, pose.q].astype(np.float64)


def xyz_rpy_to_matrix(xyz: np.ndarray, rpy_deg: np.ndarray) -> np.ndarray:
    """(4, 4) from a position and extrinsic x-y-z Euler angles in degrees (the task specs' waypoints)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy_deg, degrees=True).as_matrix()
    T[:3, 3] = xyz
    return T


def matrix_to_ee_pose_action(T: np.ndarray) -> np.ndarray:
    """(4, 4) -> (6,) position + intrinsic X-Y-Z Euler angles (rad): ManiSkill's ``pd_ee_pose`` target layout."""
    return np.r_[T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_euler("XYZ")]


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (rad) of R_a^T R_b (eq. 3's rotation distance)."""
    return float(np.arccos(np.clip((np.trace(R_a.T @ R_b) - 1) / 2, -1.0, 1.0)))


def pose_features(pose: np.ndarray) -> np.ndarray:
    """(..., 7) p + wxyz -> (..., 9) p + the rotation matrix's first two columns."""
    pose = np.asarray(pose, dtype=np.float64)
    R = Rotation.from_quat(pose.reshape(-1, 7)[:, 3:], scalar_first=True).as_matrix()
    six = np.concatenate([R[:, :, 0], R[:, :, 1]], axis=-1).reshape(*pose.shape[:-1], 6)
    return np.concatenate([pose[..., :3], six], axis=-1)


def rotation_from_6d(six: np.ndarray) -> np.ndarray:
    """(..., 6) first two rotation columns -> (..., 3, 3), Gram-Schmidt on the two columns."""
    a, b = six[..., :3], six[..., 3:]
    x = a / np.linalg.norm(a, axis=-1, keepdims=True)
    y = b - x * np.sum(x * b, axis=-1, keepdims=True)
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    return np.stack([x, y, np.cross(x, y)], axis=-1)


def features_to_matrix(f: np.ndarray) -> np.ndarray:
    """(..., 9) position + 6-D rotation -> (..., 4, 4)."""
    f = np.asarray(f, dtype=np.float64)
    T = np.zeros((*f.shape[:-1], 4, 4))
    T[..., :3, :3] = rotation_from_6d(f[..., 3:9])
    T[..., :3, 3] = f[..., :3]
    T[..., 3, 3] = 1.0
    return T


def matrix_features(T: np.ndarray) -> np.ndarray:
    """(..., 4, 4) -> (..., 9) position + 6-D rotation: the inverse of ``features_to_matrix``."""
    return np.concatenate([T[..., :3, 3], T[..., :3, 0], T[..., :3, 1]], axis=-1)


def pose_in_frame(pose: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """The 4x4 matrix of ``pose`` expressed in the frame of the pose ``frame`` (both (7,): xyz + wxyz)."""
    return np.linalg.inv(pose_to_matrix(frame)) @ pose_to_matrix(pose)


def relative_features(pose: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """(9,) features of ``pose`` expressed in the frame of the pose ``frame`` (both (7,))."""
    return matrix_features(pose_in_frame(pose, frame))

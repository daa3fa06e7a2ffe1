"""Closed-form UR10 (CB3) kinematics in NumPy: FK, geometric Jacobian, all analytic IK solutions
and the Yoshikawa manipulability index.

Frames follow the standard DH convention of Universal Robots (``T_i = Rz(q_i) Tz(d_i) Tx(a_i)
Rx(alpha_i)``); frame 0 is the robot base (the URDF's ``base_link``), frame 6 the tool flange. The
tcp is the flange frame moved ``TCP_OFFSET`` metres along its z axis (the approach direction, midway
between the gripper pads). The URDF in ``assets/robots/ur10_robotiq`` is generated from these same
constants (``scripts/assets/build_robot.py``), so this module and the simulated robot agree by construction;
``tests/agents/test_kinematics.py`` checks it against SAPIEN.

Every function takes arrays with arbitrary leading (batch) dimensions: ``q: (..., 6)``,
``T: (..., 4, 4)``; ``ik`` takes a single pose and returns ``(n, 6)`` with ``n <= 8``.
"""

from __future__ import annotations

import numpy as np

# UR10 (CB3) published DH parameters, metres / radians.
DH_D = np.array([0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922])
DH_A = np.array([0.0, -0.612, -0.5723, 0.0, 0.0, 0.0])
DH_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])

TCP_OFFSET = 0.145
"""Flange -> tcp distance along the tool z axis (m): the pad centres of the 2F-85-sized gripper."""

JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
JOINT_LOWER = np.array([-2 * np.pi, -2 * np.pi, -np.pi, -2 * np.pi, -2 * np.pi, -2 * np.pi])
JOINT_UPPER = -JOINT_LOWER
VELOCITY_LIMIT = np.deg2rad([120.0, 120.0, 180.0, 180.0, 180.0, 180.0])
"""UR10 maximum joint speeds (rad/s): 120 deg/s base and shoulder, 180 deg/s elbow and wrists."""
ACCELERATION_LIMIT = np.full(6, 4.0)
"""Joint accelerations (rad/s^2) our trajectories keep to. UR publishes no per-joint bound (its
controller accepts up to 40 rad/s^2); 4 rad/s^2 keeps a held object from slipping in the pads."""
JERK_LIMIT = np.full(6, 40.0)
"""Joint jerk (rad/s^3) our trajectories keep to; UR publishes none. Ten times the acceleration
bound: full acceleration is reached in 0.1 s (two control steps)."""
REACH = 1.4595
"""Largest distance (m) of the tcp from the shoulder point (0, 0, d1): the radius of the workspace
sphere. Found like MANIPULABILITY_MAX (Nelder-Mead from the best of 20 000 samples, which reach
1.4586); ``tests/agents/test_kinematics.py`` re-checks it."""

MANIPULABILITY_MAX = 0.35779
"""Upper bound P_manip^max of the Yoshikawa index (eq. 1 of the paper).

The index of a UR arm depends on q2..q5 only and equals |det J| (J is square), which does not change
when the reference point moves along the tool, so the bound holds for any tcp offset. Found by
maximising |det J| with Nelder-Mead from the ten best of 20 000 uniform joint samples; every start
converges to 0.357790 (``tests/agents/test_kinematics.py`` re-derives it by sampling and local search).
Uniform sampling alone underestimates it (about 0.356 at 20 000 samples)."""

_SINGULAR_EPS = 1e-9


def _as_joint_array(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 0 or q.shape[-1] != 6:
        raise ValueError(f"joint positions must have shape (..., 6), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("joint positions contain NaN or inf")
    return q


def _as_pose_array(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise ValueError(f"poses must have shape (..., 4, 4), got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError("pose contains NaN or inf")
    R = T[..., :3, :3]
    if (
        np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max() > 1e-6
        or np.abs(T[..., 3, :] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-9
    ):
        raise ValueError("pose is not a rigid transform (rotation not orthonormal or bad last row)")
    return T


def _dh(theta: np.ndarray, d: float, a: float, alpha: float) -> np.ndarray:
    """One DH transform per element of ``theta``: (...,) -> (..., 4, 4)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros(theta.shape + (4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 2], T[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = sa, ca, d
    T[..., 3, 3] = 1.0
    return T


def _tool() -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = TCP_OFFSET
    return T


def joint_frames(q: np.ndarray) -> np.ndarray:
    """Base-frame poses of DH frames 0..6 and the tcp: (..., 6) -> (..., 8, 4, 4)."""
    q = _as_joint_array(q)
    frames = [np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4))]
    for i in range(6):
        frames.append(frames[-1] @ _dh(q[..., i], DH_D[i], DH_A[i], DH_ALPHA[i]))
    frames.append(frames[-1] @ _tool())
    return np.stack(frames, axis=-3)


def fk(q: np.ndarray) -> np.ndarray:
    """Tcp pose in the robot base frame: (..., 6) -> (..., 4, 4)."""
    return joint_frames(q)[..., -1, :, :]


def jacobian(q: np.ndarray) -> np.ndarray:
    """Geometric Jacobian of the tcp in the base frame, rows (v, w): (..., 6) -> (..., 6, 6)."""
    return fk_and_jacobian(q)[1]


def fk_and_jacobian(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``fk(q)`` and ``jacobian(q)`` from one pass over the joint frames (a Newton step needs both)."""
    frames = joint_frames(q)
    z = frames[..., :6, :3, 2]  # joint i turns about z of frame i-1: (..., 6, 3)
    p = frames[..., :6, :3, 3]
    p_tcp = frames[..., -1:, :3, 3]
    J = np.empty(frames.shape[:-3] + (6, 6))
    J[..., :3, :] = np.swapaxes(np.cross(z, p_tcp - p), -1, -2)
    J[..., 3:, :] = np.swapaxes(z, -1, -2)
    return frames[..., -1, :, :], J


def manipulability(q: np.ndarray) -> np.ndarray:
    """Yoshikawa index sqrt(det(J J^T)): (..., 6) -> (...)."""
    J = jacobian(q)
    return np.sqrt(np.clip(np.linalg.det(J @ np.swapaxes(J, -1, -2)), 0.0, None))


def _rigid_inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4)."""
    R_t = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = R_t
    out[..., :3, 3] = -(R_t @ T[..., :3, 3:4])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def _wrap_near(angles: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The 2*pi-equivalents of ``angles`` (n, 6) nearest to ``ref`` (6,) inside the joint limits; NaN
    where no equivalent is inside."""
    k = np.round((ref - angles) / (2 * np.pi))
    cands = angles[..., None] + 2 * np.pi * (k[..., None] + np.array([0.0, -1.0, 1.0]))  # (n, 6, 3)
    inside = (cands >= JOINT_LOWER[:, None] - 1e-9) & (cands <= JOINT_UPPER[:, None] + 1e-9)
    dist = np.where(inside, np.abs(cands - ref[:, None]), np.inf)
    best = np.take_along_axis(cands, dist.argmin(-1)[..., None], -1)[..., 0]
    best = np.clip(best, JOINT_LOWER, JOINT_UPPER)
    return np.where(np.isfinite(dist.min(-1)), best, np.nan)


def _ik_branches(T: np.ndarray, q6_singular: np.ndarray, tol: float) -> np.ndarray:
    """The eight analytic branches (shoulder left/right x wrist flip x elbow up/down) for each tcp
    pose, solved together as arrays: (N, 4, 4) -> (N, 8, 6), NaN rows where a branch does not
    exist or misses the pose by more than ``tol``. At a wrist singularity (q5 = 0) q6 is not
    determined and is taken from ``q6_singular`` (N,)."""
    n = len(T)
    d1, d4, d5, d6 = DH_D[0], DH_D[3], DH_D[4], DH_D[5]
    a2, a3 = DH_A[1], DH_A[2]
    T06 = T @ _rigid_inverse(_tool())
    p05 = T06[:, :3, 3] - d6 * T06[:, :3, 2]
    r = np.hypot(p05[:, 0], p05[:, 1])
    reachable = r >= abs(d4)
    r = np.where(reachable, r, 1.0)

    # Shoulder (q1): two branches; wrist (q5): two per q1 -> 4; elbow (q3): two per (q1, q5) -> 8.
    psi = np.arccos(np.clip(d4 / r, -1.0, 1.0))
    q1 = np.arctan2(p05[:, 1], p05[:, 0])[:, None] + np.pi / 2 + np.stack([psi, -psi], axis=1)  # (N, 2)
    s1, c1 = np.sin(q1), np.cos(q1)
    c5 = (T06[:, 0, 3, None] * s1 - T06[:, 1, 3, None] * c1 - d4) / d6
    q1, s1, c1 = (np.repeat(v, 2, axis=1) for v in (q1, s1, c1))  # (N, 4)
    q5 = np.repeat(np.arccos(np.clip(c5, -1, 1)), 2, axis=1) * np.tile([1.0, -1.0], 2)
    ok5 = np.repeat(np.abs(c5) <= 1.0 + 1e-9, 2, axis=1) & reachable[:, None]
    s5 = np.sin(q5)
    T60 = _rigid_inverse(T06)
    x, y = T60[:, None, :3, 0], T60[:, None, :3, 1]  # (N, 1, 3)
    singular = np.abs(s5) < _SINGULAR_EPS
    s5_safe = np.where(singular, 1.0, s5)
    q6 = np.where(
        singular,
        q6_singular[:, None],
        np.arctan2((-x[..., 1] * s1 + y[..., 1] * c1) / s5_safe, (x[..., 0] * s1 - y[..., 0] * c1) / s5_safe),
    )
    T14 = (
        _rigid_inverse(_dh(q1, d1, 0.0, DH_ALPHA[0]))
        @ T06[:, None]
        @ _rigid_inverse(_dh(q5, d5, 0.0, DH_ALPHA[4]) @ _dh(q6, d6, 0.0, DH_ALPHA[5]))
    )  # (N, 4, 4, 4)
    p13 = T14[..., :3, 3] - d4 * T14[..., :3, 1]
    c3 = (p13[..., 0] ** 2 + p13[..., 1] ** 2 - a2**2 - a3**2) / (2 * a2 * a3)
    ok = np.repeat(ok5 & (np.abs(c3) <= 1.0 + 1e-9), 2, axis=1)  # (N, 8)
    q3 = np.repeat(np.arccos(np.clip(c3, -1, 1)), 2, axis=1) * np.tile([1.0, -1.0], 4)
    q1, q5, q6 = (np.repeat(v, 2, axis=1) for v in (q1, q5, q6))
    p13, T14 = np.repeat(p13, 2, axis=1), np.repeat(T14, 2, axis=1)
    q2 = np.arctan2(p13[..., 1], p13[..., 0]) - np.arctan2(a3 * np.sin(q3), a2 + a3 * np.cos(q3))
    T34 = _rigid_inverse(_dh(q2, 0.0, a2, 0.0) @ _dh(q3, 0.0, a3, 0.0)) @ T14
    q4 = np.arctan2(T34[..., 1, 0], T34[..., 0, 0])

    q = np.stack([q1, q2, q3, q4, q5, q6], axis=-1)  # (N, 8, 6)
    ok &= np.abs(fk(np.where(ok[..., None], q, 0.0)) - T[:, None]).reshape(n, 8, -1).max(axis=-1) <= tol
    return np.where(ok[..., None], q, np.nan)


def ik(T: np.ndarray, q_seed: np.ndarray | None = None, tol: float = 1e-6) -> np.ndarray:
    """Every analytic UR10 solution reaching tcp pose ``T`` (base frame, (4, 4)) within the joint limits.

    Returns ``(n, 6)``, ``0 <= n <= 8``, sorted by distance to ``q_seed`` (default zeros); each angle
    is the 2*pi-equivalent nearest to the seed. An unreachable pose gives ``(0, 6)``. At a wrist
    singularity (q5 = 0) q6 is not determined and is taken from the seed.
    """
    T = _as_pose_array(T)
    if T.shape != (4, 4):
        raise ValueError(f"ik takes one pose of shape (4, 4), got {T.shape}")
    seed = np.zeros(6) if q_seed is None else _as_joint_array(q_seed)
    if seed.shape != (6,):
        raise ValueError(f"q_seed must have shape (6,), got {seed.shape}")
    q = _ik_branches(T[None], seed[5:], tol)[0]
    q = _wrap_near(q[~np.isnan(q).any(axis=1)], seed)
    q = q[~np.isnan(q).any(axis=1)]
    q = q[np.argsort(np.linalg.norm(q - seed, axis=1), kind="stable")]
    # Branches coincide at singular poses: keep the first of each group of equal solutions.
    same = np.abs(q[:, None, :] - q[None, :, :]).max(axis=-1) <= 1e-7
    return q[~np.tril(same, k=-1).any(axis=1)]


def ik_path(T: np.ndarray, q_seed: np.ndarray, max_step: float, tol: float = 1e-6) -> tuple[np.ndarray, str]:
    """Joints along a path of tcp poses (base frame, (N, 4, 4)), all branches solved in one batch:
    at each pose the solution nearest the previous joints (the first: ``q_seed``), as ``ik`` picks it.

    Returns ``(q, stop)``: ``q`` is ``(n, 6)`` for the first ``n`` poses; ``stop`` is ``""`` when
    ``n == N``, else why pose ``n`` has none: ``"unreachable"`` (no solution within the joint
    limits) or ``"jump"`` (every solution moves a joint by more than ``max_step`` rad, i.e. the path
    needs a branch change). Singular q6 is taken from ``q_seed``.
    """
    T = _as_pose_array(T)
    if T.ndim != 3:
        raise ValueError(f"ik_path takes poses of shape (N, 4, 4), got {T.shape}")
    q = _as_joint_array(q_seed)
    if len(T) == 0:
        return np.zeros((0, 6)), ""
    out = []
    for b in _ik_branches(T, np.full(len(T), q[5]), tol):
        b = _wrap_near(b[~np.isnan(b).any(axis=1)], q)
        b = b[~np.isnan(b).any(axis=1)]
        if not len(b):
            return np.array(out).reshape(-1, 6), "unreachable"
        best = b[np.argmin(np.linalg.norm(b - q, axis=1))]
        if np.abs(best - q).max() > max_step:
            return np.array(out).reshape(-1, 6), "jump"
        out.append(q := best)
    return np.array(out).reshape(-1, 6), ""

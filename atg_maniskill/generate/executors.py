"""How an attempt turns target tcp poses into control steps: ours, or MimicGen's.

Both drive the env in ``pd_joint_pos`` and record, as the action of the paper, the commanded
absolute tcp pose of every step (``Recording.tcp_cmd``); both take per-step action noise in
MimicGen's normalized units (a fraction of ``POS_CLIP`` and ``ROT_CLIP`` per component).

- ``ik`` (ours, ``IkExecutor``): each target, perturbed by the noise, is commanded as it is, through
  our analytic IK along the whole path; a pose with no IK solution or one needing an IK branch change
  fails the attempt as ``ik`` (``demos.expert.TcpDriver``).
- ``clipped_delta`` (MimicGen's, ``ClippedDeltaExecutor``): each step commands the delta from the
  *measured* tcp pose to the target, noise added, clipped per component to ``POS_CLIP`` m and
  ``ROT_CLIP`` rad (``mimicgen/env_interfaces/robosuite.py``, ``target_pose_to_action``, with
  robosuite's OSC_POSE output limits; ``mimicgen/datagen/waypoint.py``, ``WaypointTrajectory.execute``,
  for the noise). robosuite's operational-space controller tracks it with torques; here damped
  least squares from the measured joints turns it into joint targets, which moves the arm locally
  along the delta the way OSC does and has no IK branch to lose, so this executor never fails as ``ik``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.demos.expert import TcpDriver

POS_CLIP = 0.05
"""m per step and axis: robosuite OSC_POSE's ``output_max`` for position, the scale of MimicGen's deltas."""
ROT_CLIP = 0.5
"""rad per step and axis (axis-angle components): OSC_POSE's ``output_max`` for rotation."""
DLS_DAMPING = 0.02
"""lambda of damped least squares: bounds the joint step near a singularity."""
DLS_ITERATIONS = 3
"""Newton steps from the measured joints towards the commanded pose (each a small, local move)."""


def perturb(T: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Poses (N, 4, 4) moved by noise (N, 6) in normalized units: position by noise[:3] * POS_CLIP,
    rotation by the world-frame rotation vector noise[3:] * ROT_CLIP."""
    T = T.copy()
    T[:, :3, 3] += noise[:, :3] * POS_CLIP
    T[:, :3, :3] = Rotation.from_rotvec(noise[:, 3:] * ROT_CLIP).as_matrix() @ T[:, :3, :3]
    return T


class IkExecutor(TcpDriver):
    """Ours: the targets (noise added) go through our IK; see the module docstring."""

    def track(self, targets: np.ndarray, gripper: float | np.ndarray, noise: np.ndarray | None = None) -> None:
        self.follow(targets if noise is None else perturb(targets, noise), gripper)


class ClippedDeltaExecutor(TcpDriver):
    """MimicGen's: a clipped delta from the measured pose each step; see the module docstring."""

    def track(self, targets: np.ndarray, gripper: float | np.ndarray, noise: np.ndarray | None = None) -> None:
        grippers = np.broadcast_to(gripper, len(targets))
        for t, (T_target, g) in enumerate(zip(targets, grippers)):
            T_cmd = clipped_command(self.tcp_world(), T_target, None if noise is None else noise[t])
            q = damped_least_squares(self.measured_joints(), self.T_base_world @ T_cmd)
            self._apply(q, T_cmd, float(g))
            if self.done:
                return


def clipped_command(T_now: np.ndarray, T_target: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
    """The pose MimicGen commands from ``T_now`` towards ``T_target``: the normalized delta (position
    / POS_CLIP, world rotation vector / ROT_CLIP), plus ``noise`` (6,), clipped to [-1, 1] per component."""
    delta = np.r_[
        (T_target[:3, 3] - T_now[:3, 3]) / POS_CLIP,
        Rotation.from_matrix(T_target[:3, :3] @ T_now[:3, :3].T).as_rotvec() / ROT_CLIP,
    ]
    if noise is not None:
        delta = delta + noise
    delta = np.clip(delta, -1.0, 1.0)
    T_cmd = np.eye(4)
    T_cmd[:3, 3] = T_now[:3, 3] + delta[:3] * POS_CLIP
    T_cmd[:3, :3] = Rotation.from_rotvec(delta[3:] * ROT_CLIP).as_matrix() @ T_now[:3, :3]
    return T_cmd


def damped_least_squares(q: np.ndarray, T_goal_base: np.ndarray) -> np.ndarray:
    """Joints near ``q`` that bring the tcp towards ``T_goal_base`` (robot base frame): a few damped
    Newton steps, within the joint limits. Never fails: out of reach, it gets as close as it can."""
    q = q.copy()
    for _ in range(DLS_ITERATIONS):
        T, J = kin.fk_and_jacobian(q)
        error = np.r_[
            T_goal_base[:3, 3] - T[:3, 3], Rotation.from_matrix(T_goal_base[:3, :3] @ T[:3, :3].T).as_rotvec()
        ]
        q = q + J.T @ np.linalg.solve(J @ J.T + DLS_DAMPING**2 * np.eye(6), error)
        q = np.clip(q, kin.JOINT_LOWER, kin.JOINT_UPPER)
    return q


Executor = IkExecutor | ClippedDeltaExecutor
EXECUTORS: dict[str, type[Executor]] = {"ik": IkExecutor, "clipped_delta": ClippedDeltaExecutor}

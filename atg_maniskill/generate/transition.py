"""Transitions between skills (paper IV-C-3), ours and MimicGen's.

Ours (``plan_transition``): a straight tcp line with slerped orientation from the
current pose to the next skill's initiation pose, timed by ruckig.

The path is fixed in Cartesian space; ruckig times the path parameter s in [0, 1] (one degree of
freedom, jerk-limited, starting and ending at rest). Its bounds come from the joint limits through
the path: with q(s) from IK along the line, the joint speeds are dq/ds * ds/dt, so
s' <= min_j v_j / max|dq_j/ds|, and likewise for acceleration and jerk (first order: it neglects
the path's curvature in joint space, small for these short lines). A tcp speed cap keeps the line
itself gentle. The step count follows from the limits, never from a fixed number of steps.

One addition to the paper's single line: a transition that starts lower than ``CLEARANCE_Z`` first
retreats straight up to it. Decomposed segments end where their discriminator fires -- for a place,
with the gripper just opened inside the container -- and a single line from there to the next
object would drag the fingers through the container's wall and the clutter beside it.

MimicGen's (``interpolate_transition``): the same line and slerp, but always in a fixed number of
steps (``num_interpolation_steps``, then ``num_fixed_steps`` holding the segment's first pose;
``mimicgen/datagen/waypoint.py``, ``WaypointTrajectory.merge``), whatever the distance, and no retreat.
"""

from __future__ import annotations

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory
from scipy.spatial.transform import Rotation, Slerp

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.demos.expert import MAX_JOINT_STEP, ExecutionFailure

PATH_RESOLUTION_M = 0.01
PATH_RESOLUTION_RAD = np.deg2rad(2.0)
TCP_SPEED_MAX = 0.5
"""m/s along the line."""
TCP_ROT_SPEED_MAX = np.deg2rad(90.0)
"""rad/s about the slerp axis."""
CLEARANCE_Z = 0.15
"""Height (m above the table) a low transition start first retreats to: above the storage box's
8 cm walls and the tallest clutter with the fingers' 5 cm below the tcp."""


def cartesian_path(T_from: np.ndarray, T_to: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses at path parameters ``s`` (N,): linear position, slerped rotation -> (N, 4, 4)."""
    rots = Rotation.from_matrix(np.stack([T_from[:3, :3], T_to[:3, :3]]))
    T = np.tile(np.eye(4), (len(s), 1, 1))
    T[:, :3, :3] = Slerp([0.0, 1.0], rots)(np.clip(s, 0.0, 1.0)).as_matrix()
    T[:, :3, 3] = (1 - s)[:, None] * T_from[:3, 3] + s[:, None] * T_to[:3, 3]
    return T


def interpolate_transition(T_from: np.ndarray, T_to: np.ndarray, steps: int, fixed_steps: int = 0) -> np.ndarray:
    """MimicGen's transition: ``steps`` poses evenly spaced strictly between ``T_from`` and ``T_to``,
    then ``fixed_steps`` copies of ``T_to``: (steps + fixed_steps, 4, 4). The segment that follows
    starts at ``T_to`` itself, as MimicGen's merge makes the segment's first pose the interpolation's last."""
    s = np.arange(1, steps + 1) / (steps + 1)
    return np.concatenate([cartesian_path(T_from, T_to, s), np.repeat(T_to[None], fixed_steps, axis=0)])


def plan_transition(
    T_from: np.ndarray,
    T_to: np.ndarray,
    q_from: np.ndarray,
    T_base_world: np.ndarray,
    dt: float,
    speed_scale: float = 1.0,
) -> np.ndarray:
    """World tcp poses, one per control step of ``dt`` s, from ``T_from`` (excluded) to ``T_to``
    (included): (N, 4, 4), N = 0 when already there; with a retreat to ``CLEARANCE_Z`` first when
    ``T_from`` is lower. Raises ``ExecutionFailure('ik')`` when the path leaves the workspace or needs
    an IK branch change. ``speed_scale`` scales every limit's speed."""
    legs = []
    if T_from[2, 3] < CLEARANCE_Z and np.linalg.norm(T_to[:2, 3] - T_from[:2, 3]) > PATH_RESOLUTION_M:
        T_up = T_from.copy()
        T_up[2, 3] = CLEARANCE_Z
        poses, q_from = _line(T_from, T_up, q_from, T_base_world, dt, speed_scale)
        legs.append(poses)
        T_from = T_up
    legs.append(_line(T_from, T_to, q_from, T_base_world, dt, speed_scale)[0])
    return np.concatenate(legs)


def _line(
    T_from: np.ndarray, T_to: np.ndarray, q_from: np.ndarray, T_base_world: np.ndarray, dt: float, speed_scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """One straight leg, at rest at both ends: (poses (N, 4, 4), joints at its end (6,))."""
    dist = float(np.linalg.norm(T_to[:3, 3] - T_from[:3, 3]))
    angle = float((Rotation.from_matrix(T_from[:3, :3]).inv() * Rotation.from_matrix(T_to[:3, :3])).magnitude())
    n = int(np.ceil(max(dist / PATH_RESOLUTION_M, angle / PATH_RESOLUTION_RAD)))
    if n == 0:
        return np.zeros((0, 4, 4)), q_from
    grid = cartesian_path(T_from, T_to, np.linspace(0.0, 1.0, n + 1))
    q, stop = kin.ik_path(T_base_world @ grid, q_from, MAX_JOINT_STEP)
    if stop == "unreachable":
        raise ExecutionFailure("ik", f"transition leaves the workspace at {np.round(grid[len(q), :3, 3], 3)}")
    if stop == "jump":
        raise ExecutionFailure("ik", "transition needs an IK branch change")
    dq_ds = np.abs(np.diff(q, axis=0)).max(axis=0) * n  # (6,) max |dq_j/ds| along the path
    dq_ds = np.maximum(dq_ds, 1e-9)
    v = (
        min(np.min(kin.VELOCITY_LIMIT / dq_ds), TCP_SPEED_MAX / max(dist, 1e-9), TCP_ROT_SPEED_MAX / max(angle, 1e-9))
        * speed_scale
    )
    a = np.min(kin.ACCELERATION_LIMIT / dq_ds) * speed_scale**2
    j = np.min(kin.JERK_LIMIT / dq_ds) * speed_scale**3
    s_of_t = _time_profile(v, a, j)
    steps = max(1, int(np.ceil(s_of_t.duration / dt)))
    s = np.array([s_of_t.at_time(min(k * dt, s_of_t.duration))[0][0] for k in range(1, steps + 1)])
    s[-1] = 1.0
    return cartesian_path(T_from, T_to, s), q[-1]


def _time_profile(v_max: float, a_max: float, j_max: float) -> Trajectory:
    """ruckig's time-optimal jerk-limited profile for s: 0 -> 1, at rest at both ends."""
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [1.0], [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v_max], [a_max], [j_max]
    trajectory = Trajectory(1)
    result = Ruckig(1).calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise ExecutionFailure("ik", f"ruckig could not time the transition ({result})")
    return trajectory

"""Scripted experts: the stand-ins for the paper's teleoperated source demonstrations.

An expert variant (``tasks/<task>.yaml: expert.<variant>``) is one list of waypoints per subtask,
each a tcp pose in the subtask's reference object frame, observed when the subtask starts (the
paper's assumption A3). A segment with ``carry`` gives the carried object's pose instead, and the
tcp target follows from the grasp measured at the segment's start. ``TcpDriver`` executes the
waypoints: straight tcp lines with slerped orientation, minimum-jerk timing, and our analytic IK to
``pd_joint_pos`` targets (ManiSkill's ``pd_ee_pose`` holds its last target silently when its IK fails).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.demos.sim_state import StateReader, joint_positions, root_pose
from atg_maniskill.envs.spec import TaskSpec
from atg_maniskill.geometry import matrix_to_pose_float32, pose_to_matrix, xyz_rpy_to_matrix

MAX_JOINT_STEP = 0.3
"""Largest joint change (rad) allowed in one 50 ms control step; more means an IK branch flip."""


class ExecutionFailure(RuntimeError):
    """An attempt failed; ``reason`` is one of ik, singular, subtask:<name>, timeout."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


def min_jerk(s: np.ndarray) -> np.ndarray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


@dataclass
class Recording:
    """Per-step data of one episode, kept alongside ManiSkill's own trajectory fields."""

    actions: list[np.ndarray] = field(default_factory=list)
    tcp_cmd: list[np.ndarray] = field(default_factory=list)
    gripper_cmd: list[float] = field(default_factory=list)
    states: list[dict] = field(default_factory=list)
    tcp_pose: list[np.ndarray] = field(default_factory=list)
    qpos: list[np.ndarray] = field(default_factory=list)
    object_poses: dict[str, list[np.ndarray]] = field(default_factory=dict)
    flags: list[np.ndarray] = field(default_factory=list)
    success: list[bool] = field(default_factory=list)


class TcpDriver:
    """Drives an env's tcp through our IK and records every step. ``protective_stop``: a fraction of
    ``MANIPULABILITY_MAX``; a commanded configuration below it stops the motion as ``singular``, the way
    a real UR10's controller stops near a singularity (0: never, the default; issue 35)."""

    def __init__(self, env, flag_keys: list[str], protective_stop: float = 0.0):
        self.env = env
        self.protective_stop = protective_stop
        self.unwrapped = env.unwrapped
        self.flag_keys = flag_keys
        self.T_base_world = np.linalg.inv(pose_to_matrix(self.unwrapped.agent.robot.pose.raw_pose[0]))
        self.q = self.measured_joints()
        self.T_cmd = self.tcp_world()
        self.rec = Recording()
        self.done = False
        self._reader = StateReader(env)
        self._snapshot()

    def measured_joints(self) -> np.ndarray:
        """The arm's six joint positions as the simulator has them now."""
        return self.unwrapped.agent.robot.get_qpos()[0, :6].cpu().numpy().astype(np.float64)

    def tcp_world(self) -> np.ndarray:
        return pose_to_matrix(self.unwrapped.agent.tcp_pose.raw_pose[0])

    def object_world(self, name: str) -> np.ndarray:
        return pose_to_matrix(self.unwrapped.objects[name].pose.raw_pose[0])

    def _snapshot(self) -> None:
        # Joint positions and object poses are sliced from the recorded state: one read of the
        # simulator per step instead of one per object.
        u = self.unwrapped
        state = self._reader.read()
        self.rec.states.append(state)
        self.rec.tcp_pose.append(self._reader.tcp_pose())
        self.rec.qpos.append(joint_positions(state, u.agent.robot.name))
        for name, obj in u.objects.items():
            self.rec.object_poses.setdefault(name, []).append(root_pose(state, obj.name))

    def step(self, T_world_cmd: np.ndarray, gripper: float) -> None:
        """One control step towards the commanded tcp pose."""
        self.follow(T_world_cmd[None], gripper)

    def follow(self, T_world_cmds: np.ndarray, gripper: float | np.ndarray) -> None:
        """One control step per commanded tcp pose (N, 4, 4), with the IK of the whole path solved
        at once; stops early when the task succeeds. ``gripper``: one command, or one per pose."""
        T_base = self.T_base_world @ T_world_cmds
        qs, stop = kin.ik_path(T_base, self.q, MAX_JOINT_STEP)
        for q, T, g in zip(qs, T_world_cmds, np.broadcast_to(gripper, len(T_world_cmds))):
            self._apply(q, T, float(g))
            if self.done:
                return
        if stop == "unreachable":
            raise ExecutionFailure("ik", f"no IK solution for tcp at {np.round(T_world_cmds[len(qs), :3, 3], 3)}")
        if stop == "jump":
            raise ExecutionFailure("ik", "joint jump (IK branch change) on the path")

    def follow_on(self, T_world_cmds: np.ndarray, gripper: float) -> None:
        """``follow`` after the task has succeeded, to record what follows success: every pose runs
        whether the task still holds or not, and the episode's step limit or a pose without IK ends
        it early without failing anything."""
        qs, _ = kin.ik_path(self.T_base_world @ T_world_cmds, self.q, MAX_JOINT_STEP)
        for q, T in zip(qs, T_world_cmds):
            if self._step(q, T, gripper):
                return

    def _apply(self, q: np.ndarray, T_world_cmd: np.ndarray, gripper: float) -> None:
        if self.protective_stop:
            w = float(kin.manipulability(q[None].astype(np.float64))[0])
            if w < self.protective_stop * kin.MANIPULABILITY_MAX:
                raise ExecutionFailure(
                    "singular",
                    f"protective stop: manipulability {w / kin.MANIPULABILITY_MAX:.3f} of P_max, "
                    f"below {self.protective_stop}",
                )
        if self._step(q, T_world_cmd, gripper) and not self.done:
            raise ExecutionFailure("timeout", "episode step limit reached")

    def _step(self, q: np.ndarray, T_world_cmd: np.ndarray, gripper: float) -> bool:
        """One recorded control step; whether it reached the episode's step limit."""
        self.q, self.T_cmd = q, T_world_cmd
        action = np.r_[q, gripper].astype(np.float32)
        _, _, terminated, truncated, info = self.env.step(action)
        self.rec.actions.append(action)
        self.rec.tcp_cmd.append(matrix_to_pose_float32(T_world_cmd))
        self.rec.gripper_cmd.append(gripper)
        self.rec.flags.append(np.array([bool(info[k][0]) for k in self.flag_keys]))
        self.rec.success.append(bool(info["success"][0]))
        self._snapshot()
        self.done = bool(info["success"][0])
        return bool(truncated[0])

    def move(self, T_world_goal: np.ndarray, gripper: float, speed: float, rot_speed: float, hold: int = 0) -> None:
        """Straight line + slerp to the goal, minimum-jerk timed under the speed limits (m/s, rad/s),
        then hold."""
        self.follow(self.line(T_world_goal, speed, rot_speed, hold), gripper)

    def line(self, T_world_goal: np.ndarray, speed: float, rot_speed: float, hold: int = 0) -> np.ndarray:
        """``move``'s path from the commanded pose: (steps + hold, 4, 4)."""
        start = self.T_cmd
        dist = np.linalg.norm(T_world_goal[:3, 3] - start[:3, 3])
        rots = Rotation.from_matrix(np.stack([start[:3, :3], T_world_goal[:3, :3]]))
        angle = (rots[0].inv() * rots[1]).magnitude()
        dt = 1.0 / self.unwrapped.control_freq
        # Minimum-jerk peak speed is 1.875x the mean: size the duration so the peak obeys the limit.
        steps = max(2, int(np.ceil(1.875 * max(dist / speed, angle / rot_speed) / dt)))
        slerp = Slerp([0.0, 1.0], rots)
        s = min_jerk(np.arange(1, steps + 1) / steps)
        path = np.repeat(np.eye(4)[None], steps + hold, axis=0)
        path[:steps, :3, :3] = slerp(s).as_matrix()
        path[:steps, :3, 3] = (1 - s)[:, None] * start[:3, 3] + s[:, None] * T_world_goal[:3, 3]
        path[steps:] = T_world_goal
        return path


@dataclass(frozen=True)
class TeleopStyle:
    """How a person with a haptic device differs from a script (``atg demos --style teleop``): uneven
    speed, hesitations, a millimetre tremor, and approaches that come from a different side each time."""

    speed_range: tuple[float, float] = (0.6, 1.3)
    """Each move's speed limits scaled by a uniform draw from this range."""
    hesitation_probability: float = 0.3
    """Chance that the operator pauses before a move ..."""
    hesitation_steps: tuple[int, int] = (3, 12)
    """... for this many control steps (uniform, inclusive)."""
    tremor_m: float = 0.001
    """Std (m) of the tremor on every commanded position: AR(1) noise with ``tremor_memory``."""
    tremor_memory: float = 0.9
    approach_shift_m: float = 0.03
    """The first waypoint of each segment (the approach) moves by up to this much sideways (x, y)."""


class TeleopDriver(TcpDriver):
    """``TcpDriver`` with the operator's tremor added to every commanded position."""

    def __init__(self, env, flag_keys: list[str], style: TeleopStyle, rng: np.random.Generator):
        super().__init__(env, flag_keys)
        self.style, self.rng = style, rng
        self._tremor = np.zeros(3)

    def follow(self, T_world_cmds: np.ndarray, gripper: float | np.ndarray) -> None:
        a, sigma = self.style.tremor_memory, self.style.tremor_m
        T = T_world_cmds.copy()
        for t in range(len(T)):
            self._tremor = a * self._tremor + np.sqrt(1 - a * a) * sigma * self.rng.normal(size=3)
            T[t, :3, 3] += self._tremor
        super().follow(T, gripper)


def run_expert(
    env, spec: TaskSpec, variant: str, style: TeleopStyle | None = None, rng: np.random.Generator | None = None
) -> Recording:
    """Execute one expert variant from the env's current state; returns the recording of a success
    or raises ``ExecutionFailure``. With a ``style`` (and its ``rng``), as an operator would."""
    flag_keys = [f"subtask_{k}_{s.name}" for k, s in enumerate(spec.subtasks)]
    driver = TcpDriver(env, flag_keys) if style is None else TeleopDriver(env, flag_keys, style, rng)
    for k, (subtask, segment) in enumerate(zip(spec.subtasks, spec.expert[variant])):
        T_world_ref = driver.object_world(subtask.object)  # observed before the skill starts (A3)
        T_carried_tcp = np.eye(4)
        if segment.carry:
            T_carried_tcp = np.linalg.inv(driver.object_world(segment.carry)) @ driver.tcp_world()
        for i, wp in enumerate(segment.waypoints):
            if wp.relative:
                goal = driver.T_cmd.copy()
                goal[:3, 3] += wp.xyz
            else:
                goal = T_world_ref @ xyz_rpy_to_matrix(wp.xyz, wp.rpy) @ T_carried_tcp
            speed = 1.0
            if style is not None:
                if i == 0 and not wp.relative:
                    goal = goal.copy()
                    goal[:2, 3] += rng.uniform(-style.approach_shift_m, style.approach_shift_m, 2)
                if rng.random() < style.hesitation_probability:
                    driver.follow(
                        np.repeat(
                            driver.T_cmd[None],
                            rng.integers(style.hesitation_steps[0], style.hesitation_steps[1] + 1),
                            axis=0,
                        ),
                        driver.rec.gripper_cmd[-1] if driver.rec.gripper_cmd else wp.gripper,
                    )
                speed = rng.uniform(*style.speed_range)
            driver.move(goal, wp.gripper, wp.speed * speed, np.deg2rad(wp.rot_speed) * speed, wp.hold)
            if driver.done:
                return driver.rec
        if not driver.rec.flags or not driver.rec.flags[-1][k]:
            raise ExecutionFailure(f"subtask:{subtask.name}", "not achieved after the expert's waypoints")
    raise ExecutionFailure("timeout", "all waypoints done without task success")


def subtask_ends(flags: np.ndarray) -> list[int]:
    """Ground-truth boundaries: for each subtask in order, the first step (action index) after the
    previous boundary at which its flag is true; -1 if it never is. flags: (T, K) bool."""
    ends, start = [], 0
    for k in range(flags.shape[1]):
        hits = np.flatnonzero(flags[start:, k])
        if len(hits) == 0:
            ends.append(-1)
            start = len(flags)
        else:
            ends.append(int(start + hits[0]))
            start = ends[-1]
    return ends

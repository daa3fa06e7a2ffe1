"""Importing teleoperation logs recorded on a real robot (``atg import-demos``).

Format (NPZ or CSV), all poses in the **robot base frame**, metres and unit quaternions (w, x, y, z):

- ``t`` (T,): seconds, strictly increasing;
- ``tcp_pose`` (T, 7): ``x, y, z, qw, qx, qy, qz`` of the tcp (CSV columns of those names);
- ``gripper`` (T,): closing command, 0 = open, 1 = closed;
- ``object.<name>`` (7,): each task object's pose observed before the robot touches it (the paper's
  assumption A3). In CSV, columns ``<name>.x, <name>.y, <name>.z, <name>.qw, <name>.qx, <name>.qy,
  <name>.qz``, read from the first row.

The log is resampled at the env's control rate (tcp: linear + slerp; gripper: last command) and
replayed in the simulated twin by the same tcp-pose tracking the experts use; the dataset records
how far the simulated tcp drifted from the log. A bad file raises ``LogError`` with one line
naming the problem, before anything is written.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from atg_maniskill.demos.dataset import Episode, reset_for_recording, write_dataset
from atg_maniskill.demos.expert import ExecutionFailure, TcpDriver
from atg_maniskill.envs.spec import TaskSpec
from atg_maniskill.envs.table_top import ROBOT_MOUNT
from atg_maniskill.geometry import matrix_to_pose, pose_to_matrix
from atg_maniskill.inputs import InputError, read_npz

POSE_COLUMNS = ("x", "y", "z", "qw", "qx", "qy", "qz")
MAX_REACH = 1.5
"""No UR10 tcp or task object is this far (m) from the base: larger values mean other units."""


class LogError(InputError):
    """A teleoperation log is malformed."""


@dataclass
class TeleopLog:
    t: np.ndarray  # (T,) s
    tcp_pose: np.ndarray  # (T, 7) base frame
    gripper: np.ndarray  # (T,) 0 open .. 1 closed
    objects: dict[str, np.ndarray]  # name -> (7,) base frame, before contact


MAX_CSV_BYTES = 64 * 2**20


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    if path.stat().st_size > MAX_CSV_BYTES:
        raise LogError(f"{path}: {path.stat().st_size / 2**20:.0f} MiB, more than a log can be")
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (UnicodeDecodeError, csv.Error) as e:
        raise LogError(f"{path}: not a readable CSV text file ({str(e)[:100]})") from None
    if not rows:
        raise LogError(f"{path}: no data rows")
    columns = rows[0].keys()
    missing = [c for c in ("t", *POSE_COLUMNS, "gripper") if c not in columns]
    if missing:
        raise LogError(f"{path}: missing column(s) {', '.join(missing)}")

    def column(name: str) -> np.ndarray:
        try:
            return np.array([float(r[name]) for r in rows])
        except (TypeError, ValueError):
            raise LogError(f"{path}: column {name!r} has a non-numeric value") from None

    data = {
        "t": column("t"),
        "gripper": column("gripper"),
        "tcp_pose": np.stack([column(c) for c in POSE_COLUMNS], axis=1),
    }
    for name in sorted({c.split(".")[0] for c in columns if "." in c}):
        cols = [f"{name}.{c}" for c in POSE_COLUMNS]
        absent = [c for c in cols if c not in columns]
        if absent:
            raise LogError(f"{path}: missing column(s) {', '.join(absent)}")
        try:
            data[f"object.{name}"] = np.array([float(rows[0][c]) for c in cols])
        except (TypeError, ValueError):
            raise LogError(f"{path}: object {name!r} needs numeric pose columns in the first row") from None
    return data


def read_log(path: Path, spec: TaskSpec) -> TeleopLog:
    """Load and check a log against the task; raises ``LogError`` on the first problem found."""
    path = Path(path)
    if not path.is_file():
        raise LogError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix not in (".npz", ".csv"):
        raise LogError(f"{path}: unsupported log type {suffix!r}; use .npz or .csv")
    data = read_npz(path, LogError) if suffix == ".npz" else _read_csv(path)
    missing = [k for k in ("t", "tcp_pose", "gripper") if k not in data]
    if missing:
        raise LogError(f"{path}: missing field(s) {', '.join(missing)}")
    t, tcp, grip = data["t"], data["tcp_pose"], data["gripper"]
    if t.ndim != 1 or len(t) < 2 or tcp.shape != (len(t), 7) or grip.shape != (len(t),):
        raise LogError(
            f"{path}: expected t (T,), tcp_pose (T, 7), gripper (T,) with T >= 2; got "
            f"{t.shape}, {tcp.shape}, {grip.shape}"
        )
    for name, arr in (("t", t), ("tcp_pose", tcp), ("gripper", grip)):
        bad = np.flatnonzero(~np.isfinite(arr.reshape(len(t), -1)).all(axis=1))
        if len(bad):
            raise LogError(f"{path}: {name} has NaN or inf at row {bad[0]}")
    steps = np.flatnonzero(np.diff(t) <= 0)
    if len(steps):
        raise LogError(
            f"{path}: time is not strictly increasing at row {steps[0] + 1} "
            f"({t[steps[0]]:.4f} s then {t[steps[0] + 1]:.4f} s)"
        )
    if np.abs(tcp[:, :3]).max() > MAX_REACH:
        raise LogError(
            f"{path}: tcp positions reach {np.abs(tcp[:, :3]).max():.1f}; positions must be in metres (millimetres?)"
        )
    norms = np.linalg.norm(tcp[:, 3:], axis=1)
    if np.abs(norms - 1).max() > 1e-3:
        raise LogError(
            f"{path}: tcp quaternions are not unit length (row {np.argmax(np.abs(norms - 1))}, "
            f"norm {norms[np.argmax(np.abs(norms - 1))]:.3f}); use w, x, y, z"
        )
    if grip.min() < 0 or grip.max() > 1:
        raise LogError(f"{path}: gripper must be a closing command in [0, 1], got {grip.min():.2f}..{grip.max():.2f}")
    objects = {k.split(".", 1)[1]: v for k, v in data.items() if k.startswith("object.")}
    unknown = sorted(set(objects) - set(spec.objects))
    if unknown:
        raise LogError(
            f"{path}: unknown object(s) {', '.join(unknown)} for task {spec.name}; "
            f"its objects: {', '.join(spec.objects)}"
        )
    absent = sorted(set(spec.objects) - set(objects))
    if absent:
        raise LogError(f"{path}: no pose for object(s) {', '.join(absent)} (needed before contact, A3)")
    for name, pose in objects.items():
        if pose.shape != (7,) or not np.isfinite(pose).all() or np.abs(pose[:3]).max() > MAX_REACH:
            raise LogError(f"{path}: object {name!r} pose must be 7 finite numbers in metres, got {pose}")
    return TeleopLog(t - t[0], tcp, grip, objects)


def write_log(log: TeleopLog, path: Path) -> None:
    """Write a log in the documented format (by suffix: .npz or .csv)."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        np.savez(
            path,
            t=log.t,
            tcp_pose=log.tcp_pose,
            gripper=log.gripper,
            **{f"object.{n}": p for n, p in log.objects.items()},
        )
        return
    header = ["t", *POSE_COLUMNS, "gripper"] + [f"{n}.{c}" for n in log.objects for c in POSE_COLUMNS]
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for i in range(len(log.t)):
            objs = [v for p in log.objects.values() for v in p] if i == 0 else [""] * (7 * len(log.objects))
            writer.writerow([log.t[i], *log.tcp_pose[i], log.gripper[i], *objs])


def _world_from_base(pose: np.ndarray) -> np.ndarray:
    T_world_base = pose_to_matrix(np.r_[ROBOT_MOUNT.p, ROBOT_MOUNT.q])
    return T_world_base @ pose_to_matrix(pose)


def replay_log(log: TeleopLog, spec: TaskSpec, env_kwargs: dict, seed: int = 0) -> tuple[Episode, dict]:
    """Replay in the twin; returns the episode and the drift report (mm / deg)."""
    env = gym.make(spec.env_id, **env_kwargs)
    layout = {}
    for name, pose in log.objects.items():
        T = _world_from_base(pose)
        layout[name] = [float(T[0, 3]), float(T[1, 3]), float(np.degrees(np.arctan2(T[1, 0], T[0, 0])))]
    options = reset_for_recording(env, seed, {"object_poses": layout})
    dt = 1.0 / env.unwrapped.control_freq
    times = np.minimum(np.arange(dt, log.t[-1] + 1e-9, dt), log.t[-1])
    slerp = Slerp(log.t, Rotation.from_quat(log.tcp_pose[:, 3:], scalar_first=True))
    positions = np.stack([np.interp(times, log.t, log.tcp_pose[:, i]) for i in range(3)], axis=1)
    rotations = slerp(times).as_matrix()
    closing = log.gripper[np.searchsorted(log.t, times, side="right") - 1]
    driver = TcpDriver(env, [f"subtask_{k}_{s.name}" for k, s in enumerate(spec.subtasks)])
    T_world_base = _world_from_base(np.r_[0, 0, 0, 1, 0, 0, 0])
    pos_err, rot_err = [], []
    for p, R, c in zip(positions, rotations, closing):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        T_world = T_world_base @ T
        driver.step(T_world, 1.0 - 2.0 * float(c))
        T_sim = driver.tcp_world()
        pos_err.append(np.linalg.norm(T_sim[:3, 3] - T_world[:3, 3]))
        rot_err.append(Rotation.from_matrix(T_sim[:3, :3].T @ T_world[:3, :3]).magnitude())
        if driver.done:
            break
    env.close()
    drift = dict(
        max_mm=1000 * float(np.max(pos_err)),
        mean_mm=1000 * float(np.mean(pos_err)),
        max_deg=float(np.degrees(np.max(rot_err))),
        steps=len(pos_err),
        success=driver.done,
    )
    return Episode(seed, options, "imported", driver.rec, {}), drift


def import_logs(paths: list[Path], spec: TaskSpec, out: Path) -> list[dict]:
    """Check every log, replay each, and only then write them as one dataset; returns drift reports."""
    logs = [read_log(p, spec) for p in paths]  # all checked before any simulation or writing
    kwargs = dict(control_mode="pd_joint_pos", obs_mode="state")
    episodes, reports = [], []
    for i, (path, log) in enumerate(zip(paths, logs)):
        try:
            episode, drift = replay_log(log, spec, kwargs, seed=i)
        except ExecutionFailure as e:
            raise LogError(f"{path}: the twin cannot follow the log ({e})") from None
        episode.variant = f"imported:{Path(path).name}"
        episodes.append(episode)
        reports.append(dict(file=str(path), **drift))
    write_dataset(out, spec.env_id, kwargs, spec.max_episode_steps, episodes, [s.name for s in spec.subtasks])
    return reports


def log_from_dataset(arrays: dict, object_names: list[str], control_freq: float) -> TeleopLog:
    """A source demo (``read_dataset`` arrays) as a teleoperation log: what a real robot would have
    recorded (its tcp, its gripper command, the object poses before contact)."""
    T_base_world = np.linalg.inv(_world_from_base(np.r_[0, 0, 0, 1, 0, 0, 0]))

    def to_base(raw: np.ndarray) -> np.ndarray:
        T = T_base_world @ pose_to_matrix(raw)
        return matrix_to_pose(T)

    cmd = arrays["tcp_cmd"]
    tcp = np.stack([to_base(p) for p in np.concatenate([arrays["tcp_pose"][:1], cmd])])
    gripper = np.r_[(1 - arrays["gripper_cmd"][0]) / 2, (1 - arrays["gripper_cmd"]) / 2]
    objects = {n: to_base(arrays["object_poses"][n][0]) for n in object_names}
    return TeleopLog(np.arange(len(tcp)) / control_freq, tcp, np.clip(gripper, 0, 1), objects)

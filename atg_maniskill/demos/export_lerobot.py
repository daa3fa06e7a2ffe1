"""``atg export --to lerobot``: a dataset of ours as a LeRobot v3.0 dataset, written with pyarrow and
PyAV alone (LeRobot cannot be installed beside this project's torch; ``make lerobot-check`` loads the
export with LeRobot's own ``LeRobotDataset`` in a separate venv).

Why not ManiSkill's ``convert_to_lerobot.py``: it keeps only ``qpos`` as the state and the env action,
drops the object poses, the paper's tcp action, the episode seeds and reset kwargs, numbers ``index``
from 0 in every episode (v3.0 counts frames across the dataset), writes one video file per episode
and writes in place. The layout here is the same v3.0 layout.

Per frame t (one per control step, ``fps`` = the env's control frequency):
- ``observation.state``: qpos (8) and the tcp pose (p, wxyz);
- ``observation.environment_state``: every object's pose (p, wxyz), in the spec's order;
- ``action``: the paper's action, the commanded tcp pose and the gripper command;
- ``env_action``: the recorded env action (the joint targets that replay the episode exactly; not
  named ``action.*``, which LeRobot's policies would take for a second action to predict);
- ``next.success``, ``next.done``; with ``video``, ``observation.images.global_camera``;
- per episode in ``meta/episodes``: ``atg/episode_seed``, ``atg/reset_kwargs`` (JSON) and
  ``atg/source_episode_id``, so an episode can be reset and replayed.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.envs.limits import CONTROL_FREQ
from atg_maniskill.envs.spec import spec_for_env
from atg_maniskill.inputs import output_folder

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
CAMERA_KEY = "observation.images.global_camera"
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
POSE = ["x", "y", "z", "qw", "qx", "qy", "qz"]


def _frames(episodes: list[dict], objects: list[str]) -> dict[str, np.ndarray]:
    """Every per-frame column by its LeRobot feature name, all episodes concatenated."""
    columns: dict[str, list] = {}

    def add(key: str, values) -> None:
        columns.setdefault(key, []).append(np.asarray(values))

    for i, arrays in enumerate(episodes):
        T = len(arrays["actions"])
        success = np.asarray(arrays["success"], dtype=bool)
        add("observation.state", np.concatenate([arrays["qpos"][:T], arrays["tcp_pose"][:T]], axis=1))
        add("observation.environment_state", np.concatenate([arrays["object_poses"][o][:T] for o in objects], 1))
        add("action", np.concatenate([arrays["tcp_cmd"], arrays["gripper_cmd"][:, None]], axis=1))
        add("env_action", arrays["actions"])
        add("next.success", success[1 : T + 1] if len(success) > T else success[:T])
        add("next.done", np.arange(T) == T - 1)
        add("timestamp", np.arange(T) / CONTROL_FREQ)
        add("frame_index", np.arange(T))
        add("episode_index", np.full(T, i))
    out = {k: np.concatenate(v) for k, v in columns.items()}
    out = {
        k: v.astype(np.float32) if v.dtype.kind == "f" else v.astype(np.int64) if v.dtype.kind in "iu" else v
        for k, v in out.items()
    }
    out["index"] = np.arange(len(out["timestamp"]), dtype=np.int64)
    out["task_index"] = np.zeros(len(out["timestamp"]), dtype=np.int64)
    return out


def _features(frames: dict[str, np.ndarray], objects: list[str]) -> dict[str, dict]:
    """``info.json``'s features: dtype, shape and names of every column."""
    names = {
        "observation.state": [f"q{i}" for i in range(8)] + [f"tcp.{k}" for k in POSE],
        "observation.environment_state": [f"{o}.{k}" for o in objects for k in POSE],
        "action": [f"tcp_cmd.{k}" for k in POSE] + ["gripper"],
        "env_action": [f"target_{i}" for i in range(frames["env_action"].shape[1])],
    }
    return {
        key: dict(
            dtype="bool" if v.dtype == bool else str(v.dtype),
            shape=[v.shape[1]] if v.ndim == 2 else [1],
            names=names.get(key),
        )
        for key, v in frames.items()
    }


def _stats(values: np.ndarray) -> dict[str, list]:
    """min, max, mean, std, count and quantiles per dimension (LeRobot's stats fields)."""
    values = np.asarray(values, dtype=np.float64)
    values = values.reshape(len(values), -1)
    stats = dict(
        min=values.min(0), max=values.max(0), mean=values.mean(0), std=values.std(0), count=np.array([len(values)])
    )
    stats |= {f"q{round(100 * q):02d}": np.quantile(values, q, axis=0) for q in QUANTILES}
    return {k: np.asarray(v).tolist() for k, v in stats.items()}


def _image_stats(frames: np.ndarray) -> dict[str, list]:
    """Per channel, on [0, 1], shaped (3, 1, 1) as LeRobot keeps image stats."""
    flat = frames.reshape(-1, 3).astype(np.float64) / 255.0
    base = _stats(flat)
    return {k: (np.asarray(v).reshape(3, 1, 1).tolist() if k != "count" else v) for k, v in base.items()}


def render_frames(dataset: Path, camera: str, episodes: int | None = None) -> list[np.ndarray]:
    """Per episode (the first ``episodes``, default all), the global camera's RGB at each of its frames,
    rendered from the recorded env states (T frames: the states before each action)."""
    import gymnasium as gym
    import h5py
    from mani_skill.trajectory.utils import dict_to_list_of_dicts

    import atg_maniskill  # noqa: F401  (registers the envs)
    from atg_maniskill.demos.collect import global_camera_rgb

    info = json.loads((Path(dataset) / "trajectory.json").read_text())
    env_info = info["env_info"]
    kwargs = dict(env_info["env_kwargs"], obs_mode="none", camera=camera)
    env = gym.make(env_info["env_id"], **kwargs)
    out = []
    with h5py.File(Path(dataset) / "trajectory.h5", "r") as f:
        for ep in info["episodes"][:episodes]:
            group = f[f"traj_{ep['episode_id']}"]
            env.reset(**ep["reset_kwargs"])
            states = dict_to_list_of_dicts(group["env_states"])
            T = len(group["actions"])
            frames = []
            for state in states[:T]:
                env.unwrapped.set_state_dict(state)
                frames.append(global_camera_rgb(env))
            out.append(np.stack(frames))
    env.close()
    return out


def _write_video(frames: np.ndarray, path: Path) -> dict[str, Any]:
    """Every episode's frames, in order, as one H.264 mp4 with one frame per control step."""
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    height, width = frames.shape[1:3]
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=CONTROL_FREQ)
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        stream.options = {"crf": "18", "g": "2"}  # near-lossless, a keyframe every 2 frames (fast seeks)
        for image in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return {
        "video.height": int(height),
        "video.width": int(width),
        "video.codec": "h264",
        "video.pix_fmt": "yuv420p",
        "video.is_depth_map": False,
        "video.fps": CONTROL_FREQ,
        "video.channels": 3,
        "has_audio": False,
    }


def _episode_rows(info: dict, goal: str, frames: dict[str, np.ndarray], video: bool) -> list[dict]:
    """``meta/episodes``: per episode its index range, task, per-feature stats, the video's time range
    and our extras (``atg/episode_seed``, ``atg/reset_kwargs``, ``atg/source_episode_id``)."""
    rows, start = [], 0
    lengths = np.bincount(frames["episode_index"])
    for i, (meta, length) in enumerate(zip(info["episodes"], lengths)):
        length = int(length)
        row = {
            "episode_index": i,
            "tasks": [goal],
            "length": length,
            "data/chunk_index": 0,
            "data/file_index": 0,
            "dataset_from_index": start,
            "dataset_to_index": start + length,
            "meta/episodes/chunk_index": 0,
            "meta/episodes/file_index": 0,
            "atg/episode_seed": int(meta["episode_seed"]),
            "atg/reset_kwargs": json.dumps(meta["reset_kwargs"]),
            "atg/source_episode_id": int(meta["episode_id"]),
        }
        if video:
            prefix = f"videos/{CAMERA_KEY}"
            row |= {f"{prefix}/chunk_index": 0, f"{prefix}/file_index": 0}
            row |= {f"{prefix}/from_timestamp": start / CONTROL_FREQ}
            row |= {f"{prefix}/to_timestamp": (start + length) / CONTROL_FREQ}
        for key, values in frames.items():
            row |= {f"stats/{key}/{k}": v for k, v in _stats(values[start : start + length]).items()}
        rows.append(row)
        start += length
    return rows


def export_lerobot(dataset: Path, out: Path, video: bool = False, camera: str = "maniskill") -> Path:
    """Write the LeRobot v3.0 dataset of the dataset folder ``dataset`` into ``out`` (written beside it
    and moved into place whole); returns ``out/meta/info.json``."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    info, episodes = read_dataset(Path(dataset))
    out = output_folder(Path(out), "--out", ("meta/info.json",))
    spec = spec_for_env(info["env_info"]["env_id"])
    frames = _frames(episodes, list(spec.objects))
    features = _features(frames, list(spec.objects))
    stats = {key: _stats(values) for key, values in frames.items()}
    tmp = out.parent / f".{out.name}.lerobot.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    data_path = tmp / DATA_PATH.format(chunk_index=0, file_index=0)
    data_path.parent.mkdir(parents=True)
    columns = {
        key: pa.FixedSizeListArray.from_arrays(v.ravel(), v.shape[1]) if v.ndim == 2 else pa.array(v)
        for key, v in frames.items()
    }
    pq.write_table(pa.table(columns), data_path)
    if video:
        images = np.concatenate(render_frames(Path(dataset), camera))
        path = tmp / VIDEO_PATH.format(video_key=CAMERA_KEY, chunk_index=0, file_index=0)
        features[CAMERA_KEY] = dict(
            dtype="video",
            shape=list(images.shape[1:]),
            names=["height", "width", "channels"],
            info=_write_video(images, path),
        )
        stats[CAMERA_KEY] = _image_stats(images[:: max(1, len(images) // 500)])
    rows = _episode_rows(info, spec.goal, frames, video)
    pd.DataFrame(rows).to_parquet(tmp / "meta" / "episodes" / "chunk-000" / "file-000.parquet", index=False)
    tasks = pd.DataFrame({"task_index": [0]}, index=pd.Index([spec.goal], name="task"))
    tasks.to_parquet(tmp / "meta" / "tasks.parquet")
    (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=1))
    meta_info = dict(
        codebase_version=CODEBASE_VERSION,
        robot_type="ur10_robotiq",
        total_episodes=len(episodes),
        total_frames=len(frames["index"]),
        total_tasks=1,
        chunks_size=CHUNKS_SIZE,
        data_files_size_in_mb=100,
        video_files_size_in_mb=500,
        fps=CONTROL_FREQ,
        splits={"train": f"0:{len(episodes)}"},
        data_path=DATA_PATH,
        video_path=VIDEO_PATH if video else None,
        features=features,
        atg=dict(env_id=info["env_info"]["env_id"], env_kwargs=info["env_info"]["env_kwargs"]),
    )
    (tmp / "meta" / "info.json").write_text(json.dumps(meta_info, indent=1))
    old = out.parent / f".{out.name}.lerobot.old"
    shutil.rmtree(old, ignore_errors=True)
    os.replace(out, old)
    os.replace(tmp, out)
    shutil.rmtree(old, ignore_errors=True)
    return out / "meta" / "info.json"

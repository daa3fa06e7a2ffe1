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


def _frames(info: dict, episodes: list[dict], objects: list[str]) -> dict[str, np.ndarray]:
    """Every per-frame column, all episodes concatenated."""
    columns: dict[str, list] = {k: [] for k in ("state", "env_state", "action", "env_action", "success", "done")}
    columns |= {k: [] for k in ("timestamp", "frame_index", "episode_index")}
    for i, arrays in enumerate(episodes):
        T = len(arrays["actions"])
        columns["state"].append(np.concatenate([arrays["qpos"][:T], arrays["tcp_pose"][:T]], axis=1))
        columns["env_state"].append(np.concatenate([arrays["object_poses"][o][:T] for o in objects], axis=1))
        columns["action"].append(np.concatenate([arrays["tcp_cmd"], arrays["gripper_cmd"][:, None]], axis=1))
        columns["env_action"].append(arrays["actions"])
        success = np.asarray(arrays["success"], dtype=bool)
        columns["success"].append(success[1 : T + 1] if len(success) > T else success[:T])
        columns["done"].append(np.arange(T) == T - 1)
        columns["timestamp"].append(np.arange(T) / CONTROL_FREQ)
        columns["frame_index"].append(np.arange(T))
        columns["episode_index"].append(np.full(T, i))
    out = {k: np.concatenate(v) for k, v in columns.items()}
    for key in ("state", "env_state", "action", "env_action", "timestamp"):
        out[key] = out[key].astype(np.float32)
    for key in ("frame_index", "episode_index"):
        out[key] = out[key].astype(np.int64)
    return out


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


def _feature(dtype: str, names: list[str] | None, shape: tuple[int, ...] | None = None) -> dict:
    return dict(dtype=dtype, shape=list(shape or (len(names),)), names=names)


def export_lerobot(dataset: Path, out: Path, video: bool = False, camera: str = "maniskill") -> Path:
    """Write the LeRobot v3.0 dataset of the dataset folder ``dataset`` into ``out`` (written beside it
    and moved into place whole); returns ``out/meta/info.json``."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    info, episodes = read_dataset(Path(dataset))
    out = output_folder(Path(out), "--out", ("meta/info.json",))
    spec = spec_for_env(info["env_info"]["env_id"])
    objects = list(spec.objects)
    frames = _frames(info, episodes, objects)
    n_frames, lengths = len(frames["timestamp"]), [len(a["actions"]) for a in episodes]
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(int)
    tmp = out.parent / f".{out.name}.lerobot.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "meta" / "episodes" / "chunk-000").mkdir(parents=True)

    env_action_dim = frames["env_action"].shape[1]
    features = {
        "observation.state": _feature("float32", [f"q{i}" for i in range(8)] + [f"tcp.{k}" for k in POSE]),
        "observation.environment_state": _feature("float32", [f"{o}.{k}" for o in objects for k in POSE]),
        "action": _feature("float32", [f"tcp_cmd.{k}" for k in POSE] + ["gripper"]),
        "env_action": _feature("float32", [f"target_{i}" for i in range(env_action_dim)]),
        "next.success": _feature("bool", None, (1,)),
        "next.done": _feature("bool", None, (1,)),
        "timestamp": _feature("float32", None, (1,)),
        "frame_index": _feature("int64", None, (1,)),
        "episode_index": _feature("int64", None, (1,)),
        "index": _feature("int64", None, (1,)),
        "task_index": _feature("int64", None, (1,)),
    }
    vector = {"observation.state": "state", "observation.environment_state": "env_state", "action": "action"}
    vector["env_action"] = "env_action"
    table = {
        key: pa.FixedSizeListArray.from_arrays(frames[col].ravel(), frames[col].shape[1]) for key, col in vector.items()
    }
    table |= {
        "next.success": pa.array(frames["success"]),
        "next.done": pa.array(frames["done"]),
        "timestamp": pa.array(frames["timestamp"]),
        "frame_index": pa.array(frames["frame_index"]),
        "episode_index": pa.array(frames["episode_index"]),
        "index": pa.array(np.arange(n_frames, dtype=np.int64)),
        "task_index": pa.array(np.zeros(n_frames, dtype=np.int64)),
    }
    data_path = tmp / DATA_PATH.format(chunk_index=0, file_index=0)
    data_path.parent.mkdir(parents=True)
    pq.write_table(pa.table(table), data_path)

    stats = {key: _stats(frames[col]) for key, col in vector.items()}
    stats |= {k: _stats(frames[c]) for k, c in (("next.success", "success"), ("next.done", "done"))}
    stats |= {k: _stats(frames[k]) for k in ("timestamp", "frame_index", "episode_index")}
    stats |= {"index": _stats(np.arange(n_frames)), "task_index": _stats(np.zeros(n_frames))}
    if video:
        rendered = render_frames(Path(dataset), camera)
        all_frames = np.concatenate(rendered)
        video_info = _write_video(
            all_frames, tmp / VIDEO_PATH.format(video_key=CAMERA_KEY, chunk_index=0, file_index=0)
        )
        shape = all_frames.shape[1:]
        features[CAMERA_KEY] = dict(
            dtype="video", shape=list(shape), names=["height", "width", "channels"], info=video_info
        )
        stats[CAMERA_KEY] = _image_stats(all_frames[:: max(1, len(all_frames) // 500)])

    rows = []
    for i, (meta, start, length) in enumerate(zip(info["episodes"], starts, lengths)):
        row = {
            "episode_index": i,
            "tasks": [spec.goal],
            "length": length,
            "data/chunk_index": 0,
            "data/file_index": 0,
            "dataset_from_index": int(start),
            "dataset_to_index": int(start + length),
            "meta/episodes/chunk_index": 0,
            "meta/episodes/file_index": 0,
            "atg/episode_seed": int(meta["episode_seed"]),
            "atg/reset_kwargs": json.dumps(meta["reset_kwargs"]),
            "atg/source_episode_id": int(meta["episode_id"]),
        }
        if video:
            prefix = f"videos/{CAMERA_KEY}"
            row |= {f"{prefix}/chunk_index": 0, f"{prefix}/file_index": 0}
            row |= {
                f"{prefix}/from_timestamp": start / CONTROL_FREQ,
                f"{prefix}/to_timestamp": (start + length) / CONTROL_FREQ,
            }
        episode = slice(int(start), int(start + length))
        for key, col in {**vector, "next.success": "success", "next.done": "done", "timestamp": "timestamp"}.items():
            row |= {f"stats/{key}/{k}": v for k, v in _stats(frames[col][episode]).items()}
        rows.append(row)
    pd.DataFrame(rows).to_parquet(tmp / "meta" / "episodes" / "chunk-000" / "file-000.parquet", index=False)
    pd.DataFrame({"task_index": [0]}, index=pd.Index([spec.goal], name="task")).to_parquet(
        tmp / "meta" / "tasks.parquet"
    )
    (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=1))
    meta_info = dict(
        codebase_version=CODEBASE_VERSION,
        robot_type="ur10_robotiq",
        total_episodes=len(episodes),
        total_frames=n_frames,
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

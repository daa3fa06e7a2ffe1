"""``atg export``: a dataset of ours in robomimic's HDF5 layout, for robomimic's own dataset class.

The layout is robomimic's (v0.3): ``data/demo_<i>`` with ``actions``, ``rewards``, ``dones``,
``obs/<key>`` and ``next_obs/<key>``, ``num_samples`` on each demo, ``total`` and ``env_args`` on
``data``. ``actions`` are the recorded env actions (``env_args.env_kwargs.control_mode``, the targets
that replay the episode exactly); ``actions_tcp`` beside them is the paper's action, the commanded
world-frame tcp pose (p, wxyz) and the gripper command, for policies trained on that instead. Each
demo's ``episode_seed`` and ``reset_kwargs`` (JSON) say how to reset our env to its first state.

LeRobot's layout is written by ``demos/export_lerobot.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from atg_maniskill.demos.config import EXPORT_FORMATS, ExportFormat
from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.files import replacing
from atg_maniskill.inputs import output_folder

ROBOMIMIC_GYM_ENV_TYPE = 2
"""robomimic's ``EnvType.GYM_TYPE``: the env is made by ``gym.make(env_name, **env_kwargs)``."""


def low_dim_observations(arrays: dict) -> dict[str, np.ndarray]:
    """The (T+1, d) per-step observations of one episode, named as in the env's ``extra``."""
    obs = {"qpos": arrays["qpos"], "tcp_pose": arrays["tcp_pose"]}
    obs.update({f"{name}_pose": poses for name, poses in sorted(arrays["object_poses"].items())})
    return {k: np.asarray(v, dtype=np.float32) for k, v in obs.items()}


def export_robomimic(dataset: Path, out: Path) -> Path:
    """Write ``out/dataset.hdf5`` from the dataset folder ``dataset`` (atomically); returns its path.
    A bad dataset is a ``DatasetError`` naming the file."""
    info, episodes = read_dataset(Path(dataset))
    out = output_folder(Path(out), "--out", ("dataset.hdf5",))
    path = out / "dataset.hdf5"
    env_info = info["env_info"]
    with replacing(path) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        total = 0
        for i, (meta, arrays) in enumerate(zip(info["episodes"], episodes)):
            T = len(arrays["actions"])
            demo = data.create_group(f"demo_{i}")
            demo.attrs["num_samples"] = T
            demo.attrs["episode_seed"] = int(meta["episode_seed"])
            demo.attrs["reset_kwargs"] = json.dumps(meta["reset_kwargs"])
            demo.attrs["source_episode_id"] = int(meta["episode_id"])
            demo.create_dataset("actions", data=np.asarray(arrays["actions"], dtype=np.float32))
            tcp_action = np.concatenate([arrays["tcp_cmd"], arrays["gripper_cmd"][:, None]], axis=1)
            demo.create_dataset("actions_tcp", data=tcp_action.astype(np.float32))
            success = np.asarray(arrays["success"], dtype=bool)[:T]
            demo.create_dataset("rewards", data=success.astype(np.float32))
            dones = np.zeros(T, dtype=np.int64)
            dones[-1] = 1
            demo.create_dataset("dones", data=dones)
            for key, values in low_dim_observations(arrays).items():
                demo.create_dataset(f"obs/{key}", data=values[:-1])
                demo.create_dataset(f"next_obs/{key}", data=values[1:])
            total += T
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps(
            dict(env_name=env_info["env_id"], type=ROBOMIMIC_GYM_ENV_TYPE, env_kwargs=env_info["env_kwargs"])
        )
    return path


def export_dataset(dataset: Path, to: ExportFormat, out: Path, video: bool = False, camera: str = "maniskill") -> Path:
    """Export the dataset folder ``dataset`` as ``to`` into ``out``; returns the file written (robomimic)
    or the export's ``meta/info.json`` (lerobot)."""
    if to not in EXPORT_FORMATS:
        raise ValueError(f"unknown export format {to!r}; choose from {', '.join(EXPORT_FORMATS)}")
    if to == "lerobot":
        from atg_maniskill.demos.export_lerobot import export_lerobot

        return export_lerobot(dataset, out, video=video, camera=camera)
    return export_robomimic(dataset, out)

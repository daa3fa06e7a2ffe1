"""Reading a dataset (``dataset.py`` says the format): every reader's checks -- recorded by us, in the
recorded control mode, numeric actions within the joints' turn, unique episode ids, object poses of
the env's own objects -- and the upgrade of an older format when a command reads it. A bad file is
one ``DatasetError`` naming it."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from atg_maniskill.demos.dataset import (
    ACTION_DIM,
    DATASET_FORMAT,
    EPISODE_FIELDS,
    JOINT_TARGET_MAX,
    RECORDED_CONTROL_MODE,
    STEP_ARRAYS,
    DatasetError,
)
from atg_maniskill.envs.spec import spec_for_env, task_names
from atg_maniskill.files import write_json
from atg_maniskill.inputs import read_json, require

log = logging.getLogger(__name__)


def upgrade_episode_meta(meta: dict[str, Any]) -> bool:
    """Give one format-1 episode's ``reset_kwargs`` the rebuild its replay needs; True if it changed."""
    options = meta.setdefault("reset_kwargs", {}).setdefault("options", {})
    if options.get("reconfigure") is True:
        return False
    options["reconfigure"] = True
    return True


def upgrade_dataset_json(json_path: Path) -> str | None:
    """Bring a format-1 ``trajectory.json`` to ``DATASET_FORMAT`` in place (atomically); returns the
    note to show the user, or None when the file is current.

    Generated episodes were always recorded from a rebuilt scene, so adding ``reconfigure`` makes them
    replay exactly. Format-1 source, expert and imported demos were recorded after plain resets, which
    no ``reset_kwargs`` can reproduce: they get the rebuild too (their replay no longer depends on the
    episodes replayed before them), and the note says to record them again for an exact replay."""
    json_path = Path(json_path)
    info = read_trajectory_json(json_path)
    if info.get("atg_format", 1) >= DATASET_FORMAT:
        return None
    changed = [ep for ep in info["episodes"] if upgrade_episode_meta(ep)]
    info["atg_format"] = DATASET_FORMAT
    write_json(json_path, info)
    note = (
        f"{json_path}: older dataset format; added the scene rebuild (reset_kwargs.options.reconfigure) "
        f"to {len(changed)} of {len(info['episodes'])} episodes, so that ManiSkill's replay tool resets "
        "them as they were recorded"
    )
    unsure = sum("attempt" not in ep for ep in changed)
    if unsure:
        note += (
            f"; {unsure} of them are not generated and were recorded after plain resets, which no "
            "reset can reproduce: record them again (atg demos / atg import-demos) for an exact replay"
        )
    return note


def read_dataset_info(folder: Path) -> dict[str, Any]:
    """A dataset folder's ``trajectory.json``, checked (and upgraded, with a note); ``DatasetError`` otherwise."""
    h5_path, json_path = Path(folder) / "trajectory.h5", Path(folder) / "trajectory.json"
    if not h5_path.is_file() or not json_path.is_file():
        raise DatasetError(f"no dataset in {folder} (expected trajectory.h5 and trajectory.json)")
    info = read_trajectory_json(json_path)
    if info.get("atg_format", 1) < DATASET_FORMAT and (note := upgrade_dataset_json(json_path)):
        log.warning("note: %s", note)
        info = read_trajectory_json(json_path)
    return info


def read_trajectory_json(json_path: Path) -> dict[str, Any]:
    """A ``trajectory.json`` (ManiSkill's format, ours or not) checked for what every reader needs;
    ``DatasetError`` otherwise."""
    info = read_json(json_path, DatasetError)
    require(info, json_path, {"env_info": dict, "episodes": list}, DatasetError)
    require(info["env_info"], json_path, {"env_id": str, "env_kwargs": dict}, DatasetError)
    for i, ep in enumerate(info["episodes"]):
        try:
            require(ep, json_path, EPISODE_FIELDS, DatasetError)
        except DatasetError as e:
            raise DatasetError(f"{e} (episode {i})") from None
    if not isinstance(info.get("atg_format", 1), int):
        raise DatasetError(f"{json_path}: atg_format {info['atg_format']!r} is not a format number")
    env_id = info["env_info"]["env_id"]
    if spec_for_env(env_id) is None:
        raise DatasetError(f"{json_path}: env_id {env_id!r} is not one of ours (the envs of {', '.join(task_names())})")
    seen: set[int] = set()
    for ep in info["episodes"]:
        if ep["episode_id"] in seen:
            raise DatasetError(f"{json_path}: episode_id {ep['episode_id']} is listed twice")
        seen.add(ep["episode_id"])
    return info


def check_recorded_by_us(info: dict[str, Any], json_path: Path) -> None:
    """The control mode every dataset of ours records (``RECORDED_CONTROL_MODE``), in the env's
    kwargs and in each episode."""
    modes = {info["env_info"]["env_kwargs"].get("control_mode", RECORDED_CONTROL_MODE)}
    modes |= {ep.get("control_mode", RECORDED_CONTROL_MODE) for ep in info["episodes"]}
    if modes != {RECORDED_CONTROL_MODE}:
        wrong = sorted(str(m) for m in modes - {RECORDED_CONTROL_MODE})
        raise DatasetError(
            f"{json_path}: control mode {', '.join(wrong)}; datasets of ours record "
            f"{RECORDED_CONTROL_MODE} (atg replay converts them to other modes)"
        )


def check_actions(actions: np.ndarray, where: str, joint_targets: bool) -> None:
    """(T, ACTION_DIM) finite numbers; with ``joint_targets``, arm targets within the joints' turn
    and the gripper command in [-1, 1]."""
    if actions.dtype.kind not in "fiu":
        raise DatasetError(f"{where}: actions hold {actions.dtype} values, not numbers")
    if actions.ndim != 2 or actions.shape[1] != ACTION_DIM or len(actions) == 0:
        raise DatasetError(f"{where}: actions have shape {actions.shape}, expected (T, {ACTION_DIM}) with T > 0")
    if not np.isfinite(actions).all():
        raise DatasetError(f"{where}: actions holds NaN or inf")
    if joint_targets:
        if np.abs(actions[:, :6]).max() > JOINT_TARGET_MAX:
            raise DatasetError(
                f"{where}: an arm joint target of {np.abs(actions[:, :6]).max():.3g} rad, beyond the "
                f"joints' +-{JOINT_TARGET_MAX:.2f}"
            )
        if np.abs(actions[:, 6]).max() > 1.0 + 1e-6:
            raise DatasetError(f"{where}: a gripper action of {np.abs(actions[:, 6]).max():.3g}, outside [-1, 1]")


def _episode_arrays(g: h5py.Group, where: str, body_states: bool, objects: list[str]) -> dict[str, Any]:
    if "atg" not in g:
        raise DatasetError(
            f"{where}: no atg/ group, so not a dataset of ours (a plain ManiSkill trajectory, such "
            "as one converted by atg replay?); train on the dataset atg demos, atg generate or "
            "atg import-demos wrote"
        )
    missing = [k for k in ("actions", "success") if k not in g] + [
        f"atg/{k}" for k in (*STEP_ARRAYS, "object_poses") if k not in g["atg"]
    ]
    if missing:
        raise DatasetError(f"{where}: lacks {', '.join(missing)}")
    arrays = {"actions": g["actions"][()], "success": g["success"][()]}
    for key, item in g["atg"].items():
        arrays[key] = {n: d[()] for n, d in item.items()} if isinstance(item, h5py.Group) else item[()]
    named = {k: v for k, v in arrays.items() if k != "object_poses"} | arrays["object_poses"]
    for key, values in named.items():
        if np.asarray(values).dtype.kind not in "fiub":
            raise DatasetError(f"{where}: {key} holds {np.asarray(values).dtype} values, not numbers")
    check_actions(arrays["actions"], where, joint_targets=True)
    if set(arrays["object_poses"]) != set(objects):
        raise DatasetError(
            f"{where}: holds the poses of {', '.join(sorted(arrays['object_poses']))}, but its env's "
            f"objects are {', '.join(sorted(objects))} (a dataset of another task?)"
        )
    T = len(arrays["actions"])
    expected = dict(tcp_pose=(T + 1, 7), tcp_cmd=(T, 7), gripper_cmd=(T,), qpos=(T + 1, 8))
    for key, shape in expected.items():
        if arrays[key].shape != shape:
            raise DatasetError(f"{where}: atg/{key} has shape {arrays[key].shape}, expected {shape}")
    for name, poses in arrays["object_poses"].items():
        if poses.shape != (T + 1, 7):
            raise DatasetError(f"{where}: atg/object_poses/{name} has shape {poses.shape}, expected {(T + 1, 7)}")
    for key in expected:
        if not np.isfinite(arrays[key]).all():
            raise DatasetError(f"{where}: atg/{key} holds NaN or inf")
    if body_states:
        states = g["env_states"]
        arrays["body_states"] = {n: d[()] for n, d in states["actors"].items()}
        arrays["body_states"].update({n: d[:, :13] for n, d in states["articulations"].items()})
    return arrays


def read_dataset(folder: Path, body_states: bool = False) -> tuple[dict, list[dict[str, Any]]]:
    """The json metadata and, per episode, its arrays (``actions`` and the ``atg/`` extras; with
    ``body_states``, also ``body_states``: actor or articulation name -> (T+1, 13) simulator
    states of the body (of the root link): p, wxyz, linear and angular velocity).
    ``DatasetError`` (one line naming the file) for a missing, damaged or foreign dataset."""
    info = read_dataset_info(folder)
    h5_path, json_path = Path(folder) / "trajectory.h5", Path(folder) / "trajectory.json"
    objects = list(spec_for_env(info["env_info"]["env_id"]).objects)
    episodes = []
    with _opened(h5_path) as f:
        for ep in info["episodes"]:
            name = f"traj_{ep['episode_id']}"
            if name not in f:
                raise DatasetError(f"{h5_path}: no group {name}, which {json_path.name} lists")
            episodes.append(_episode_arrays(f[name], f"{h5_path}: {name}", body_states, objects))
    check_recorded_by_us(info, json_path)  # after the atg/ checks, whose message says more
    return info, episodes


@contextmanager
def _opened(h5_path: Path) -> Iterator[h5py.File]:
    """``h5_path`` open for reading; h5py's errors on a truncated or damaged file become one
    ``DatasetError`` line (our own ``DatasetError`` passes through)."""
    try:
        with h5py.File(h5_path, "r") as f:
            yield f
    except DatasetError:
        raise
    except (OSError, KeyError, TypeError, ValueError, RuntimeError) as e:
        raise DatasetError(
            f"{h5_path}: not a readable HDF5 file, truncated or damaged ({str(e).splitlines()[0][:100]})"
        ) from None


def check_trajectory_file(h5_path: Path) -> dict[str, Any]:
    """A ManiSkill trajectory of one of our envs (ours, or converted by ``atg replay``) checked before
    ManiSkill's replay tool gets it: its json, then every episode's actions (and our extras, where it
    has them). Returns the json; ``DatasetError`` naming the file otherwise."""
    h5_path = Path(h5_path)
    json_path = h5_path.with_suffix(".json")
    info = read_trajectory_json(json_path)
    objects = list(spec_for_env(info["env_info"]["env_id"]).objects)
    mode = info["env_info"]["env_kwargs"].get("control_mode", RECORDED_CONTROL_MODE)
    ours = False  # some episode has our atg/ extras, so the file must be in our recorded mode
    with _opened(h5_path) as f:
        for ep in info["episodes"]:
            name = f"traj_{ep['episode_id']}"
            where = f"{h5_path}: {name}"
            if name not in f or "actions" not in f[name]:
                raise DatasetError(f"{h5_path}: no group {name} with actions, which {json_path.name} lists")
            if "atg" in f[name]:
                _episode_arrays(f[name], where, False, objects)
                ours = True
            else:
                check_actions(f[name]["actions"][()], where, joint_targets=mode == RECORDED_CONTROL_MODE)
    if ours:
        check_recorded_by_us(info, json_path)
    return info


def demo_difference(first: list[dict[str, Any]], second: list[dict[str, Any]]) -> float | None:
    """The largest absolute difference between two datasets' demos (``read_dataset``'s episodes),
    episode by episode, over every array they record (actions, commands, observed tcp and object
    poses, joints, flags); None where their episode counts, lengths or arrays differ. Two sources
    whose difference is a rounding error give a policy the same demos, whichever setting made them."""

    def flat(episode: dict[str, Any]) -> dict[str, np.ndarray]:
        return {
            f"{key}/{name}" if isinstance(value, dict) else key: np.asarray(array, dtype=np.float64)
            for key, value in episode.items()
            for name, array in (value.items() if isinstance(value, dict) else [(key, value)])
        }

    if len(first) != len(second):
        return None
    largest = 0.0
    for x, y in zip(map(flat, first), map(flat, second)):
        if x.keys() != y.keys() or any(x[k].shape != y[k].shape for k in x):
            return None
        largest = max([largest, *(float(np.abs(x[k] - y[k]).max()) for k in x if x[k].size)])
    return largest

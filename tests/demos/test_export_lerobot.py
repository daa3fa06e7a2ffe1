"""``atg export --to lerobot``: the LeRobot v3.0 layout, checked without LeRobot (``make lerobot-check``
loads it with LeRobot's own classes): every required ``info.json`` field, the parquet schema, the
episode index ranges, the values against the source dataset, the video's frames; bad input is one
line."""

import json
import subprocess
import sys
from pathlib import Path

import av
import numpy as np
import pyarrow.parquet as pq
import pytest

from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.demos.export_lerobot import CAMERA_KEY, export_lerobot
from atg_maniskill.envs.limits import CONTROL_FREQ
from atg_maniskill.envs.spec import load_spec
from tests.per_task import PerTask

REQUIRED_INFO = {
    "codebase_version": str,
    "robot_type": str,
    "total_episodes": int,
    "total_frames": int,
    "total_tasks": int,
    "chunks_size": int,
    "data_files_size_in_mb": int,
    "video_files_size_in_mb": int,
    "fps": int,
    "splits": dict,
    "data_path": str,
    "features": dict,
}
INDEX_FEATURES = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64", "index": "int64"}


# Button with its video; mouse (two objects) state-only. T0 (four objects) is the same check on demos that
# take 48 s to generate, so it runs in make test-slow.
TASKS = ["button_pressing", "mouse_placement", pytest.param("storage_box_t0", marks=pytest.mark.slow)]


@pytest.fixture(scope="module")
def exported(generated, tmp_path_factory):
    """task -> (source folder, export root), exported on first use: button with its video, the rest state-only."""

    def export(task: str) -> tuple[Path, Path]:
        root = tmp_path_factory.mktemp(f"lerobot_{task}") / "export"
        export_lerobot(generated[task], root, video=task == "button_pressing")
        return generated[task], root

    return PerTask(export)


@pytest.mark.parametrize("task", TASKS)
def test_info_json_has_every_v3_field_and_the_features_say_dtype_shape_and_names(exported, task):
    source, root = exported[task]
    info = json.loads((root / "meta" / "info.json").read_text())
    for key, kind in REQUIRED_INFO.items():
        assert isinstance(info[key], kind), key
    assert info["codebase_version"] == "v3.0" and info["fps"] == CONTROL_FREQ == 20
    _, episodes = read_dataset(source)
    assert info["total_episodes"] == len(episodes) and info["splits"] == {"train": f"0:{len(episodes)}"}
    assert info["total_frames"] == sum(len(e["actions"]) for e in episodes)
    for key, dtype in {**INDEX_FEATURES, "task_index": "int64"}.items():
        assert info["features"][key]["dtype"] == dtype and info["features"][key]["shape"] == [1]
    objects = len(load_spec(task).objects)
    shapes = {"observation.state": 15, "observation.environment_state": 7 * objects, "action": 8}
    for key, n in shapes.items():
        feature = info["features"][key]
        assert feature["dtype"] == "float32" and feature["shape"] == [n] and len(feature["names"]) == n
    assert (info["video_path"] is not None) == (task == "button_pressing")
    tasks = pq.read_table(root / "meta" / "tasks.parquet").to_pandas()
    assert list(tasks.index) == [load_spec(task).goal] and list(tasks.task_index) == [0]


@pytest.mark.parametrize("task", TASKS)
def test_the_parquet_schema_and_the_episode_ranges_follow_the_v3_layout(exported, task):
    source, root = exported[task]
    info = json.loads((root / "meta" / "info.json").read_text())
    data = pq.read_table(root / info["data_path"].format(chunk_index=0, file_index=0))
    non_video = {k for k, f in info["features"].items() if f["dtype"] != "video"}
    assert set(data.column_names) == non_video
    for key, feature in info["features"].items():
        if feature["dtype"] == "float32" and feature["shape"] != [1]:
            assert data.schema.field(key).type.list_size == feature["shape"][0], key
            assert str(data.schema.field(key).type.value_type) == "float"
    table = data.to_pandas()
    assert (table["index"].to_numpy() == np.arange(info["total_frames"])).all()  # counted across the dataset
    episodes = pq.read_table(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pandas()
    assert list(episodes.episode_index) == list(range(info["total_episodes"]))
    assert episodes.dataset_from_index.iloc[0] == 0 and episodes.dataset_to_index.iloc[-1] == info["total_frames"]
    assert (episodes.dataset_from_index.to_numpy()[1:] == episodes.dataset_to_index.to_numpy()[:-1]).all()
    meta, arrays = read_dataset(source)
    for (_, row), ep_meta, ep in zip(episodes.iterrows(), meta["episodes"], arrays):
        rows = table.iloc[row["dataset_from_index"] : row["dataset_to_index"]]
        T = len(ep["actions"])
        assert row["length"] == T and (rows.episode_index == row["episode_index"]).all()
        assert (rows.frame_index.to_numpy() == np.arange(T)).all()
        np.testing.assert_allclose(rows.timestamp.to_numpy(), np.arange(T) / 20, atol=1e-6)
        action = np.stack(rows.action.to_numpy())
        np.testing.assert_allclose(action, np.c_[ep["tcp_cmd"], ep["gripper_cmd"]], atol=1e-6)
        np.testing.assert_allclose(np.stack(rows.env_action.to_numpy()), ep["actions"], atol=1e-6)
        assert bool(rows["next.done"].iloc[-1]) and not rows["next.done"].iloc[:-1].any()
        assert bool(rows["next.success"].iloc[-1])  # generated demos end at their first success
        assert row["atg/episode_seed"] == ep_meta["episode_seed"]
        assert json.loads(row["atg/reset_kwargs"]) == ep_meta["reset_kwargs"]
        assert list(row["tasks"]) == [load_spec(task).goal]


def test_the_video_holds_one_frame_per_row_and_each_episode_its_time_range(exported):
    _, root = exported["button_pressing"]
    info = json.loads((root / "meta" / "info.json").read_text())
    feature = info["features"][CAMERA_KEY]
    assert feature["dtype"] == "video" and feature["shape"] == [128, 128, 3]
    assert feature["info"]["video.fps"] == 20 and feature["info"]["video.codec"] == "h264"
    path = root / info["video_path"].format(video_key=CAMERA_KEY, chunk_index=0, file_index=0)
    with av.open(str(path)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) == info["total_frames"] and frames[0].shape == (128, 128, 3)
    assert np.std(frames[0]) > 5  # a picture of the scene, not a blank frame
    episodes = pq.read_table(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pandas()
    start = episodes[f"videos/{CAMERA_KEY}/from_timestamp"].to_numpy()
    np.testing.assert_allclose(start, episodes.dataset_from_index / 20)
    np.testing.assert_allclose(episodes[f"videos/{CAMERA_KEY}/to_timestamp"], episodes.dataset_to_index / 20)


def test_exporting_a_folder_that_is_not_a_dataset_is_one_line_and_exit_2(tmp_path):
    command = [sys.executable, "-m", "atg_maniskill.cli", "export", str(tmp_path), "--to", "lerobot"]
    out = subprocess.run([*command, "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and str(tmp_path) in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "out" / "meta").exists()


def test_an_export_never_overwrites_a_folder_of_other_data(exported, tmp_path):
    source, _ = exported["mouse_placement"]
    (tmp_path / "mine.txt").write_text("keep")
    command = [sys.executable, "-m", "atg_maniskill.cli", "export", str(source), "--to", "lerobot"]
    out = subprocess.run([*command, "--out", str(tmp_path)], capture_output=True, text=True)
    assert out.returncode == 2 and "already holds other data" in out.stderr
    assert (tmp_path / "mine.txt").read_text() == "keep"

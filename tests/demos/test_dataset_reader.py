"""demos/dataset_reader.py: comparing two datasets' demos."""

import shutil

import h5py
import pytest

from atg_maniskill.demos.dataset_reader import demo_difference, read_dataset


def test_demo_difference_is_the_largest_change_anywhere_and_none_for_other_demos(generated, source, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(generated["mouse_placement"], copy)
    demos = read_dataset(generated["mouse_placement"])[1]
    assert demo_difference(demos, read_dataset(copy)[1]) == 0.0
    with h5py.File(copy / "trajectory.h5", "r+") as f:
        f["traj_1/atg/object_poses/mouse"][7, 0] += 0.002  # 2 mm in one observed pose
    moved = read_dataset(copy)[1]
    assert demo_difference(demos, moved) == pytest.approx(0.002, abs=1e-6)
    assert demo_difference(moved, demos) == pytest.approx(0.002, abs=1e-6)
    other = read_dataset(source["mouse_placement"])[1]
    assert demo_difference(demos, other) is None  # other demos, other lengths

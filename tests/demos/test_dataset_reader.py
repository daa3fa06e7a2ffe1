"""demos/dataset_reader.py: comparing two datasets' demos."""

import shutil

import h5py
import pytest

from atg_maniskill.demos.dataset_reader import demo_difference


def test_demo_difference_is_the_largest_change_anywhere_and_none_for_other_demos(generated, source, tmp_path):
    demos = generated["mouse_placement"]
    copy = tmp_path / "copy"
    shutil.copytree(demos, copy)
    assert demo_difference(demos, copy) == 0.0
    with h5py.File(copy / "trajectory.h5", "r+") as f:
        f["traj_1/atg/object_poses/mouse"][7, 0] += 0.002  # 2 mm in one observed pose
    assert demo_difference(demos, copy) == pytest.approx(0.002, abs=1e-6)
    assert demo_difference(copy, demos) == pytest.approx(0.002, abs=1e-6)
    assert demo_difference(demos, source["mouse_placement"]) is None  # other demos, other lengths

"""``atg export --to robomimic``: generated datasets load in robomimic's own dataset class and keep
every step; bad input is one line."""

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.demos.export import export_robomimic, low_dim_observations

robomimic_dataset = pytest.importorskip("robomimic.utils.dataset", reason="robomimic is installed by make install")


def _robomimic_dataset(path, obs_keys, seq_length=1):
    import robomimic.utils.obs_utils as obs_utils

    obs_utils.initialize_obs_utils_with_obs_specs({"obs": {"low_dim": list(obs_keys)}})
    return robomimic_dataset.SequenceDataset(
        hdf5_path=str(path),
        obs_keys=tuple(obs_keys),
        dataset_keys=("actions", "actions_tcp", "rewards", "dones"),
        frame_stack=1,
        seq_length=seq_length,
        pad_seq_length=True,
        hdf5_cache_mode="all",
        load_next_obs=True,
    )


# T0's dataset takes 37 s idle to load step by step: make test-slow; button's stays in the default run
@pytest.mark.parametrize("task", ["button_pressing", pytest.param("storage_box_t0", marks=pytest.mark.slow)])
def test_a_generated_dataset_loads_in_robomimic_with_every_step(generated, tmp_path, task):
    info, episodes = read_dataset(generated[task])
    path = export_robomimic(generated[task], tmp_path)
    obs_keys = sorted(low_dim_observations(episodes[0]))
    data = _robomimic_dataset(path, obs_keys)
    steps = [len(e["actions"]) for e in episodes]
    assert len(data) == sum(steps) and data.n_demos == len(episodes)
    first_of_demo_1 = data[steps[0]]  # robomimic orders demo_0, demo_1, ...
    np.testing.assert_allclose(first_of_demo_1["actions"][0], episodes[1]["actions"][0], atol=1e-6)
    np.testing.assert_allclose(first_of_demo_1["obs"]["tcp_pose"][0], episodes[1]["tcp_pose"][0], atol=1e-6)
    np.testing.assert_allclose(first_of_demo_1["next_obs"]["tcp_pose"][0], episodes[1]["tcp_pose"][1], atol=1e-6)
    last = data[steps[0] - 1]
    assert last["dones"][0] == 1 and last["rewards"][0] == 1.0  # a generated demo ends in success
    assert last["actions_tcp"].shape == (1, 8)
    with h5py.File(path, "r") as f:
        env_args = json.loads(f["data"].attrs["env_args"])
        assert env_args["env_name"] == info["env_info"]["env_id"]
        assert env_args["env_kwargs"]["control_mode"] == info["env_info"]["env_kwargs"]["control_mode"]
        assert json.loads(f["data/demo_0"].attrs["reset_kwargs"]) == info["episodes"][0]["reset_kwargs"]


def test_robomimic_sequences_for_a_diffusion_policy_window(generated, tmp_path):
    path = export_robomimic(generated["button_pressing"], tmp_path)
    data = _robomimic_dataset(path, ["qpos", "tcp_pose", "button_pose"], seq_length=16)
    item = data[0]
    assert item["actions"].shape == (16, 7) and item["obs"]["qpos"].shape == (16, 8)


def test_exporting_a_folder_that_is_not_a_dataset_is_one_line(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "atg_maniskill.cli",
            "export",
            str(tmp_path),
            "--to",
            "robomimic",
            "--out",
            str(tmp_path / "out"),
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and str(tmp_path) in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "out" / "dataset.hdf5").exists()

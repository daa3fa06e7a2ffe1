"""The checks of ManiSkill's own ``tests/test_envs.py`` obs-mode cases, written here for our envs:
through ManiSkill's CPUGymWrapper (numpy leaves, Python scalars, unbatched 128 x 128 sensors with
their camera parameters) and without it (batched tensors). ManiSkill runs them on its own tasks; our
envs pass them with their default camera."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

import atg_maniskill  # noqa: F401
from atg_maniskill.envs.spec import load_spec, task_names
from tests.envs.observations import leaves

ENV_IDS = [load_spec(t).env_id for t in task_names()]
OBS_MODES = ["state", "state_dict", "rgb", "rgbd", "depth+segmentation", "pointcloud"]


def _all_of(x, types) -> bool:
    return all(isinstance(leaf, tuple(types)) for leaf in leaves(x))


def _check_sensors(obs, struct, batch: tuple[int, ...], int16) -> None:
    for cam in obs["sensor_data"]:
        data, param = obs["sensor_data"][cam], obs["sensor_param"][cam]
        if struct.rgb:
            assert data["rgb"].shape == (*batch, 128, 128, 3)
        if struct.depth:
            assert data["depth"].shape == (*batch, 128, 128, 1) and data["depth"].dtype == int16
        if struct.segmentation:
            assert data["segmentation"].shape == (*batch, 128, 128, 1) and data["segmentation"].dtype == int16
        assert param["extrinsic_cv"].shape == (*batch, 3, 4)
        assert param["intrinsic_cv"].shape == (*batch, 3, 3)
        assert param["cam2world_gl"].shape == (*batch, 4, 4)


def _check_pointcloud(obs, batch: tuple[int, ...], int16) -> None:
    xyzw = obs["pointcloud"]["xyzw"]
    n = xyzw.shape[-2]
    assert xyzw.shape == (*batch, n, 4) and obs["pointcloud"]["rgb"].shape == (*batch, n, 3)
    assert obs["pointcloud"]["segmentation"].shape == (*batch, n, 1)
    assert obs["pointcloud"]["segmentation"].dtype == int16


@pytest.mark.slow
@pytest.mark.parametrize("obs_mode", OBS_MODES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_obs_modes_through_maniskills_cpu_gym_wrapper(env_id, obs_mode):
    env = CPUGymWrapper(gym.make(env_id, obs_mode=obs_mode))
    env.action_space.seed(0)
    scalars = [np.ndarray, bool, float, int]
    obs, _ = env.reset(seed=0)
    assert _all_of(obs, scalars)
    struct = env.unwrapped.obs_mode_struct
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert _all_of(obs, scalars) and _all_of(info, scalars)
        assert isinstance(reward, float) and isinstance(terminated, bool) and isinstance(truncated, bool)
        if obs_mode == "pointcloud":
            _check_pointcloud(obs, (), np.int16)
        elif struct.visual.rgb or struct.visual.depth or struct.visual.segmentation:
            _check_sensors(obs, struct.visual, (), np.int16)
        if struct.state:
            assert (obs["state"] if isinstance(obs, dict) else obs).ndim == 1
        if struct.state_dict:
            assert isinstance(obs, dict) and "agent" in obs and "extra" in obs
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("obs_mode", OBS_MODES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_obs_modes_as_batched_tensors(env_id, obs_mode):
    env = gym.make(env_id, obs_mode=obs_mode)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    assert _all_of(obs, [torch.Tensor])
    struct = env.unwrapped.obs_mode_struct
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert _all_of(obs, [torch.Tensor]) and _all_of(info, [torch.Tensor])
        assert all(isinstance(x, torch.Tensor) for x in (reward, terminated, truncated))
        if obs_mode == "pointcloud":
            _check_pointcloud(obs, (1,), torch.int16)
        elif struct.visual.rgb or struct.visual.depth or struct.visual.segmentation:
            _check_sensors(obs, struct.visual, (1,), torch.int16)
    env.close()

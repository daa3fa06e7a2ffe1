"""The staged dense reward on every task: it rises along a source demo and peaks at success, random
actions score low, and it is never NaN."""

import json

import gymnasium as gym
import h5py
import numpy as np
import pytest

import atg_maniskill  # noqa: F401
from atg_maniskill.envs.spec import load_spec, task_names

LARGE_STORAGE = ("storage_box_t1", "storage_box_t2")
"""T0 with 7 and 10 objects: T0 covers the storage box in the default run, these two in the slow one."""


def replay_rewards(folder, episode=0):
    """Normalized dense rewards and success along one source demo, replayed from its first state."""
    info = json.loads((folder / "trajectory.json").read_text())
    meta = info["episodes"][episode]
    env = gym.make(info["env_info"]["env_id"], **dict(info["env_info"]["env_kwargs"], reward_mode="normalized_dense"))
    env.reset(**meta["reset_kwargs"])
    with h5py.File(folder / "trajectory.h5", "r") as f:
        actions = f[f"traj_{meta['episode_id']}"]["actions"][()]
    rewards, success = [], []
    for a in actions:
        _, r, _, _, step_info = env.step(a)
        rewards.append(float(r[0]))
        success.append(bool(step_info["success"][0]))
    env.close()
    return np.array(rewards), np.array(success)


@pytest.mark.parametrize(
    # tea's 28 s idle and T1's and T2's longer runs go to make test-slow; the other five stay by default
    "task",
    [t if t not in (*LARGE_STORAGE, "tea_pouring") else pytest.param(t, marks=pytest.mark.slow) for t in task_names()],
)
def test_the_reward_rises_along_a_source_demo_and_peaks_at_success(source, task):
    rewards, success = replay_rewards(source[task])
    assert np.isfinite(rewards).all() and (rewards >= 0).all() and (rewards <= 1).all()
    assert success[-1] and rewards[-1] == 1.0
    assert (rewards[~success] < 1.0).all()  # the maximum is success's alone
    quarter = len(rewards) // 4
    assert rewards[-quarter:].mean() > rewards[quarter : 2 * quarter].mean() > rewards[:quarter].mean() - 1e-6
    # each subtask done lifts the reward by a stage: it never falls more than a stage's shaping
    assert np.diff(rewards).min() > -1.0 / (len(load_spec(task).subtasks) + 1)


@pytest.mark.parametrize("task", task_names())
def test_random_actions_score_low_and_never_nan(task):
    env = gym.make(load_spec(task).env_id, reward_mode="normalized_dense")
    rewards = []
    for episode in range(2):
        env.reset(seed=episode)
        rewards += [float(env.step(env.action_space.sample())[1][0]) for _ in range(30)]
    env.close()
    assert np.isfinite(rewards).all()
    assert np.mean(rewards) < 0.25

"""The fast state reader gives exactly ManiSkill's ``get_state_dict``, on every task, with the arm and
the objects moving."""

import gymnasium as gym
import numpy as np
import pytest

from atg_maniskill.agents.ur10_robotiq import REST_QPOS
from atg_maniskill.demos.collect import demo_env_kwargs
from atg_maniskill.demos.sim_state import StateReader, joint_velocities
from atg_maniskill.envs.spec import load_spec, task_names


def _maniskill_state(env) -> dict:
    return {k: {n: t[0].numpy() for n, t in v.items()} for k, v in env.unwrapped.get_state_dict().items()}


@pytest.mark.parametrize("task", task_names())
def test_reader_equals_get_state_dict(task):
    env = gym.make(load_spec(task).env_id, **demo_env_kwargs(randomize_dynamics=True))
    env.reset(seed=3)
    reader = StateReader(env)
    rng = np.random.default_rng(0)
    for obj in env.unwrapped.objects.values():  # make the velocities non-trivial
        if getattr(obj, "px_body_type", None) == "dynamic":
            obj.set_linear_velocity(rng.normal(0, 0.2, (1, 3)))
    target, moving = np.r_[REST_QPOS, 0.0], set()
    for step in range(12):
        target[:6] += rng.normal(0, 0.02, 6)
        env.step(target.astype(np.float32))
        expected, got = _maniskill_state(env), reader.read()
        assert np.array_equal(reader.tcp_pose(), env.unwrapped.agent.tcp_pose.raw_pose[0].numpy())
        assert got.keys() == expected.keys()
        for kind in expected:
            assert got[kind].keys() == expected[kind].keys()
            for name, value in expected[kind].items():
                assert got[kind][name].dtype == value.dtype
                assert np.array_equal(got[kind][name], value), (step, kind, name)
                if np.abs(value[7:13] if kind == "actors" else joint_velocities(expected, name)).max() > 1e-3:
                    moving.add(name)
    assert env.unwrapped.agent.robot.name in moving
    assert len(moving) > 1 or not got.get("actors"), "no object moved: the velocity fields went untested"
    env.close()

"""The wide layout range (``layout="wide"``, issue 35): seeded, reaching past the default range up to
each object's ``wide_xy_half_range``, and every layout still feasible for the expert."""

import gymnasium as gym
import numpy as np
import pytest

from atg_maniskill.demos.collect import attempt, demo_env_kwargs
from atg_maniskill.envs.spec import load_spec

TASK = "mouse_placement"


def _mouse_xy(env, seed):
    env.reset(seed=seed, options=dict(reconfigure=True))
    return env.unwrapped.objects["mouse"].pose.raw_pose[0, :2].numpy().astype(float)


def test_the_wide_range_is_seeded_and_reaches_past_the_default_one():
    spec = load_spec(TASK).objects["mouse"]
    wide = gym.make(load_spec(TASK).env_id, obs_mode="none", layout="wide")
    default = gym.make(load_spec(TASK).env_id, obs_mode="none")
    xy = np.array([_mouse_xy(wide, s) for s in range(40)])
    np.testing.assert_array_equal(xy[:5], [_mouse_xy(wide, s) for s in range(5)])
    offset = np.abs(xy - spec.xy)
    assert (offset <= np.array(spec.wide_xy_half_range) + 1e-6).all()
    assert (offset > np.array(spec.xy_half_range)).any(axis=1).sum() >= 5  # past the default range
    d = np.array([_mouse_xy(default, s) for s in range(10)])
    assert (np.abs(d - spec.xy) <= np.array(spec.xy_half_range) + 1e-6).all()
    wide.close(), default.close()


@pytest.mark.parametrize(
    "task, variant", [(TASK, "tilted_a"), pytest.param("cup_hanging", "hook_mid", marks=pytest.mark.slow)]
)
def test_every_wide_layout_keeps_a_feasible_expert_demo(task, variant):
    spec = load_spec(task)
    env = gym.make(spec.env_id, **demo_env_kwargs(False, "wide"))
    for seed in range(3):
        assert attempt(env, spec, variant, 5_000_000 + seed, {}).recording.success[-1]
    env.close()


def test_an_unknown_layout_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown layout 'edge'; use one of default, wide"):
        gym.make(load_spec(TASK).env_id, obs_mode="none", layout="edge")

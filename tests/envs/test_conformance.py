"""ManiSkill conformance, over every registered ``ATG-*`` env, in the manner of ManiSkill's own env
tests: every obs mode x every control mode, seeded resets, state round trips, NaN actions,
rendering, reconfiguration, and Gymnasium's checker against ManiSkill's PickCube."""

import inspect

import gymnasium as gym
import gymnasium.utils.env_checker as env_checker
import mani_skill.envs  # noqa: F401  (registers PickCube, the reference)
import numpy as np
import pytest
import torch
from mani_skill.utils.registration import REGISTERED_ENVS
from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

import atg_maniskill
from tests.envs.observations import leaves

atg_maniskill.load_envs()  # ManiSkill's registry holds our envs once their modules are loaded

ENV_IDS = sorted(
    e
    for e, spec in REGISTERED_ENVS.items()
    if e.startswith("ATG-") and spec.cls.__module__.startswith("atg_maniskill.")
)
"""The package's envs (a test module may register helper envs of its own)."""
OBS_MODES = ["none", "state", "state_dict", "sensor_data", "rgb", "depth", "segmentation", "rgbd", "pointcloud"]
SMALL_CAMERAS = dict(width=64, height=48)
"""Conformance does not need 640 x 480 pictures (test_tasks checks those); small ones keep it fast."""


def _control_modes() -> list[str]:
    """The agent's control modes, the default first."""
    env = gym.make("ATG-EmptyTable-v1", obs_mode="none")
    modes = list(env.unwrapped.agent.supported_control_modes)
    env.close()
    return modes


CONTROL_MODES = _control_modes()


def _as_numpy(obs) -> list[np.ndarray]:
    return [np.asarray(t.cpu() if isinstance(t, torch.Tensor) else t) for t in leaves(obs)]


def _assert_obs_equal(a, b, atol=0.0):
    left, right = _as_numpy(a), _as_numpy(b)
    assert len(left) == len(right)
    for x, y in zip(left, right):
        np.testing.assert_allclose(x, y, atol=atol, rtol=0)


def test_every_atg_env_is_covered():
    assert len(ENV_IDS) == 9 and "ATG-EmptyTable-v1" in ENV_IDS
    assert CONTROL_MODES[0] == "pd_joint_delta_pos" and len(CONTROL_MODES) >= 4


@pytest.mark.parametrize("control_mode", CONTROL_MODES)
@pytest.mark.parametrize("obs_mode", OBS_MODES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_obs_mode_and_control_mode_takes_random_steps(make_env, env_id, obs_mode, control_mode):
    env = make_env(env_id, obs_mode=obs_mode, control_mode=control_mode, sensor_configs=SMALL_CAMERAS)
    env.action_space.seed(0)
    obs, info = env.reset(seed=0)
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert torch.isfinite(torch.as_tensor(reward)).all()
        assert "success" in info and info["success"].dtype == torch.bool
        for leaf in leaves(obs):
            if isinstance(leaf, torch.Tensor) and leaf.is_floating_point():
                assert torch.isfinite(leaf).all()
    if obs_mode == "state":
        assert obs.shape == env.observation_space.shape
    elif obs_mode == "none":
        assert not _as_numpy(obs) or all(a.size == 0 for a in _as_numpy(obs))
    elif obs_mode != "state_dict":
        assert "sensor_data" in obs or "pointcloud" in obs


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_seeded_reset_repeats_after_other_episodes(make_env, env_id):
    env = make_env(env_id, obs_mode="state")
    env.action_space.seed(0)
    first, _ = env.reset(seed=2000)
    for _ in range(3):
        env.step(env.action_space.sample())
    env.reset(seed=17)
    env.step(env.action_space.sample())
    again, _ = env.reset(seed=2000)
    _assert_obs_equal(first, again)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_seeded_sequence_of_unseeded_resets_repeats(make_env, env_id):
    """The episodes after a seeded reset follow from its seed. ManiSkill seeds torch for an
    unseeded reset only with ``enhanced_determinism=True`` (PickCube behaves the same way)."""
    env = make_env(env_id, obs_mode="state", enhanced_determinism=True)

    def sequence():
        obs = [env.reset(seed=2000)[0]]
        obs += [env.reset()[0] for _ in range(3)]
        return obs

    first, again = sequence(), sequence()
    for a, b in zip(first, again):
        _assert_obs_equal(a, b)
    if env_id != "ATG-EmptyTable-v1":  # the empty table has nothing to randomize
        assert not np.allclose(_as_numpy(first[1])[0], _as_numpy(first[2])[0])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_get_state_set_state_restores_the_observation(make_env, env_id):
    env = make_env(env_id, obs_mode="state_dict")
    env.action_space.seed(0)
    env.reset(seed=0)
    for _ in range(5):
        env.step(env.action_space.sample())
    unwrapped = env.unwrapped
    state = unwrapped.get_state_dict()
    before = unwrapped.get_obs()
    for _ in range(5):
        env.step(env.action_space.sample())
    unwrapped.set_state_dict(state)
    _assert_obs_equal(before, unwrapped.get_obs(), atol=1e-5)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_nan_action_is_refused(make_env, env_id):
    env = make_env(env_id, obs_mode="none")
    env.reset(seed=0)
    action = env.action_space.sample()
    action[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(action)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rgb_array_rendering_gives_an_image(make_env, env_id):
    env = make_env(env_id, obs_mode="none", render_mode="rgb_array", human_render_camera_configs=SMALL_CAMERAS)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (1, 48, 64, 3) and frame.dtype == torch.uint8
    assert frame.float().std() > 5


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reconfigure_rebuilds_the_same_scene(make_env, env_id):
    env = make_env(env_id, obs_mode="state")
    plain, _ = env.reset(seed=3)
    rebuilt, _ = env.reset(seed=3, options=dict(reconfigure=True))
    _assert_obs_equal(plain, rebuilt, atol=1e-6)
    env.step(env.action_space.sample())


def _checker_results(env_id: str) -> dict[str, str]:
    """Each of Gymnasium's env checks (and ``check_env`` itself) -> "ok" or the error's first line,
    through ManiSkill's CPU wrapper."""
    env = CPUGymWrapper(gym.make(env_id, obs_mode="state"))
    checks = {
        name: fn
        for name, fn in inspect.getmembers(env_checker, inspect.isfunction)
        if name.startswith("check_") and next(iter(inspect.signature(fn).parameters)) == "env"
    }
    results = {}
    for name, check in checks.items():
        try:
            check(env, skip_render_check=True) if name == "check_env" else check(env)
            results[name] = "ok"
        except Exception as error:  # noqa: BLE001  (the outcome is what is compared)
            results[name] = f"{type(error).__name__}: {str(error).splitlines()[0][:80]}"
    env.close()
    return results


@pytest.fixture(scope="module")
def pick_cube_checks() -> dict[str, str]:
    return _checker_results("PickCube-v1")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env_agrees_with_pick_cube(pick_cube_checks, env_id):
    """Our envs pass every Gymnasium check that PickCube passes. With ManiSkill 3.0.1 and Gymnasium
    1.x, both fail the same two: ManiSkill seeds its own generators, not ``env.np_random``, which
    ``check_reset_seed_determinism`` and ``check_step_determinism`` (so ``check_env``) expect."""
    ours = _checker_results(env_id)
    assert ours == pick_cube_checks
    assert sum(v == "ok" for v in ours.values()) >= 4

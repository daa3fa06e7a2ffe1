"""GPU-batched envs (``sim_backend="physx_cuda"``, ``num_envs`` > 1), over every task: reset, step,
partial reset, per-env layouts and per-env dynamics, tea particles included.

They need CUDA and skip without it. `scripts/install/device_check.sh` runs them (and bench/gpu.py) on a lent
GPU machine; docs/tasks.md records what they gave.
"""

import gymnasium as gym
import pytest
import torch

from atg_maniskill.envs.spec import load_spec, task_names

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA (physx_cuda); CPU-only machine")

TASKS = task_names()
NUM_ENVS = 8


@pytest.fixture
def gpu_env():
    envs = []

    def make(task: str, **kwargs):
        env = gym.make(load_spec(task).env_id, num_envs=NUM_ENVS, sim_backend="physx_cuda", **kwargs)
        envs.append(env)
        return env

    yield make
    for env in envs:
        env.close()


def _object_xy(env) -> dict[str, torch.Tensor]:
    return {name: obj.pose.p[:, :2].clone() for name, obj in env.unwrapped.objects.items()}


@pytest.mark.parametrize("task", TASKS)
def test_batched_reset_and_step_give_per_env_layouts(gpu_env, task):
    env = gpu_env(task, obs_mode="state", reward_mode="normalized_dense")
    obs, _ = env.reset(seed=0)
    assert obs.shape[0] == NUM_ENVS and obs.is_cuda
    spec = load_spec(task)
    moving = next(n for n, o in spec.objects.items() if any(o.xy_half_range))
    xy = _object_xy(env)[moving]
    assert torch.unique(xy, dim=0).shape[0] == NUM_ENVS  # each env its own layout
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert reward.shape == (NUM_ENVS,) and torch.isfinite(reward).all()
    assert ((reward >= 0) & (reward <= 1)).all()
    assert info["success"].shape == (NUM_ENVS,)


@pytest.mark.parametrize("task", TASKS)
def test_a_partial_reset_moves_only_the_envs_it_names(gpu_env, task):
    env = gpu_env(task, obs_mode="state")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    before = _object_xy(env)
    chosen = torch.tensor([1, 5], device=env.unwrapped.device)
    env.reset(options=dict(env_idx=chosen))
    after = _object_xy(env)
    others = torch.tensor([i for i in range(NUM_ENVS) if i not in (1, 5)], device=chosen.device)
    moved = [name for name, o in load_spec(task).objects.items() if any(o.xy_half_range)]
    for name in before:
        torch.testing.assert_close(after[name][others], before[name][others], atol=2e-3, rtol=0)
    assert any(not torch.allclose(after[n][chosen], before[n][chosen]) for n in moved)
    env.step(env.action_space.sample())


@pytest.mark.parametrize("task", [t for t in TASKS if any(o.friction for o in load_spec(t).objects.values())])
def test_dynamics_are_drawn_per_env_when_the_scene_is_built(gpu_env, task):
    env = gpu_env(task, obs_mode="state", randomize_dynamics=True)
    env.reset(seed=0)
    spec = load_spec(task)
    name = next(n for n, o in spec.objects.items() if o.friction)
    frictions = env.unwrapped.dynamics[name]["friction"]
    assert len(frictions) == NUM_ENVS and len(set(frictions)) == NUM_ENVS
    lo, hi = spec.objects[name].friction
    assert all(lo <= f <= hi for f in frictions)
    bodies = env.unwrapped.objects[name]._bodies
    assert [b.get_collision_shapes()[0].physical_material.static_friction for b in bodies] == pytest.approx(frictions)
    env.step(env.action_space.sample())
    with pytest.raises(ValueError, match="physx_cpu"):
        env.reset(options={"dynamics": {name: {"friction": 0.5}}})


def test_tea_particles_start_in_each_envs_teapot(gpu_env):
    env = gpu_env("tea_pouring", obs_mode="state")
    env.reset(seed=0)
    unwrapped = env.unwrapped
    pot = unwrapped.teapot.pose.p
    for particle in unwrapped.particles:
        assert (torch.linalg.norm(particle.pose.p[:, :2] - pot[:, :2], dim=1) < 0.06).all()
    env.reset(options=dict(env_idx=torch.tensor([2], device=unwrapped.device)))
    pot = unwrapped.teapot.pose.p
    for particle in unwrapped.particles:
        assert (torch.linalg.norm(particle.pose.p[:, :2] - pot[:, :2], dim=1) < 0.06).all()

"""Shared test helpers: envs on the CPU simulator and tcp motion through our analytic IK."""

from __future__ import annotations

import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import atg_maniskill  # noqa: F401  (registers the envs)
from atg_maniskill.agents import kinematics as kin
from tests.per_task import PerTask


def pytest_configure(config):
    """Under pytest-xdist the workers share the cores: each worker's torch gets its share of them for
    its OpenMP threads, and idle OpenMP threads sleep instead of spinning (OMP_WAIT_POLICY=PASSIVE), as
    do those of every process a test starts, which inherits both. With spinning threads, three
    evaluation and training tests took 197 s on two workers here against 44 s passive. (Alone, passive
    threads halve a training's speed, so this is the tests' setting, not the package's.) This runs
    before any test module imports torch, which is what reads them."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if workers > 1:
        os.environ.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // workers)))
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def pose_matrix(pose) -> np.ndarray:
    """Batched ManiSkill ``Pose`` (first env) -> (4, 4) numpy."""
    return pose.to_transformation_matrix()[0].cpu().numpy().astype(np.float64)


def rotation_error(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (rad) of the rotation between two rotation matrices, well-conditioned near zero."""
    return float(Rotation.from_matrix(R_a.T @ R_b).magnitude())


def base_T_tcp(env) -> np.ndarray:
    """Tcp pose in the robot base frame, from the simulator."""
    agent = env.unwrapped.agent
    return np.linalg.inv(pose_matrix(agent.robot.pose)) @ pose_matrix(agent.tcp_pose)


def move_tcp(env, T_base_goal: np.ndarray, steps: int, gripper: float) -> None:
    """Drive the tcp on a straight line to ``T_base_goal`` (orientation held) with pd_joint_pos."""
    agent = env.unwrapped.agent
    q = agent.robot.get_qpos()[0, :6].cpu().numpy().astype(np.float64)
    start = kin.fk(q)
    for s in np.linspace(0.0, 1.0, steps + 1)[1:]:
        T = T_base_goal.copy()
        T[:3, 3] = (1 - s) * start[:3, 3] + s * T_base_goal[:3, 3]
        sols = kin.ik(T, q_seed=q)
        assert len(sols), f"IK failed on the test path at {T[:3, 3]}"
        q = sols[0]
        env.step(np.r_[q, gripper].astype(np.float32))


@pytest.fixture(scope="session", autouse=True)
def keep_renderer():
    """One render system held for the whole session. SAPIEN tears its renderer down whenever the last
    render system goes, i.e. after each test's env, and building it again (lavapipe compiling every
    shader) costs ~6 s per env with cameras; held, it costs that once."""
    import sapien
    import torch

    yield (
        sapien.render.RenderSystem(sapien.Device("cpu"))
        if not torch.cuda.is_available()
        else sapien.render.RenderSystem()
    )


@pytest.fixture
def make_env():
    envs = []

    def make(env_id: str = "ATG-EmptyTable-v1", **kwargs):
        env = gym.make(env_id, **kwargs)
        envs.append(env)
        return env

    yield make
    for env in envs:
        env.close()


@pytest.fixture(scope="session")
def source(tmp_path_factory):
    """Source datasets of every task, recorded once per test session: task -> folder."""
    from atg_maniskill.demos.collect import collect_source

    def record(task: str) -> Path:
        folder = tmp_path_factory.mktemp(task)
        collect_source(task, folder)
        return folder

    return PerTask(record)


@pytest.fixture(scope="session")
def skills(source, tmp_path_factory):
    """Skill libraries decomposed (synth backend) from the session's source demos: task -> folder."""
    from atg_maniskill.decompose.pipeline import decompose
    from atg_maniskill.envs.spec import load_spec

    def decompose_one(task: str) -> Path:
        out = tmp_path_factory.mktemp(f"skills_{task}")
        decompose(load_spec(task), source[task], out)
        return out

    return PerTask(decompose_one)


@pytest.fixture(scope="session")
def generated(skills, tmp_path_factory):
    """Two generated (autotrialgen) demos per task, from the session's skill libraries: task -> folder."""
    from atg_maniskill.generate.config import GenerateConfig
    from atg_maniskill.generate.runner import generate

    def generate_two(task: str) -> Path:
        out = tmp_path_factory.mktemp(f"generated_{task}")
        generate(GenerateConfig(task, num=2, seed=0, skills=skills[task], out=out, progress=False))
        return out

    return PerTask(generate_two)


@pytest.fixture(scope="session")
def ray_cluster():
    """A local Ray head node for the session: (address, environment for its clients).

    Ray >= 2.61 requires a token on every cluster (older versions ignore these variables)."""
    import os
    import secrets
    import shutil
    import socket
    import subprocess
    import sys

    ray = shutil.which("ray", path=os.path.dirname(sys.executable))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(16))
    started = subprocess.run(
        [
            ray,
            "start",
            "--head",
            "--port",
            str(port),
            "--num-cpus",
            "2",
            "--include-dashboard",
            "false",
            "--disable-usage-stats",
        ],
        capture_output=True,
        text=True,
        env=env,
    )
    assert started.returncode == 0, started.stderr[-2000:]
    try:
        yield f"127.0.0.1:{port}", env
    finally:
        subprocess.run([ray, "stop", "--force"], capture_output=True, env=env)


@pytest.fixture(scope="session")
def smoke_checkpoint(source, tmp_path_factory):
    """A 20-iteration smoke policy on button pressing's source demos: (folder, summary)."""
    from atg_maniskill.policy.config import TrainConfig
    from atg_maniskill.policy.train import train

    out = tmp_path_factory.mktemp("ckpt")
    summary = train(TrainConfig(source["button_pressing"], out, preset="smoke", iters=20, progress=False))
    return out, summary

"""The scripted experts: source demos succeed, re-target to random layouts, fail honestly when
sabotaged, and their datasets replay through ManiSkill's own tool."""

import dataclasses
import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from atg_maniskill.demos.collect import collect_retargeted, demo_env_kwargs
from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.demos.expert import ExecutionFailure, TcpDriver, run_expert
from atg_maniskill.envs.spec import load_spec, task_names

TASKS = task_names()
LARGE_STORAGE = ("storage_box_t1", "storage_box_t2")
"""T0 with 7 and 10 objects: T0 covers the storage box in the default run, these two in the slow one."""


@pytest.mark.parametrize(
    "task", [t if t not in LARGE_STORAGE else pytest.param(t, marks=pytest.mark.slow) for t in TASKS]
)
def test_source_demos_succeed_with_subtasks_in_order(source, task):
    spec = load_spec(task)
    info, episodes = read_dataset(source[task])
    assert len(episodes) == len(spec.source_demos) == len(info["episodes"])
    assert (source[task] / "scene.png").stat().st_size > 10_000
    assert info["env_info"]["env_id"] == spec.env_id
    for meta, ep in zip(info["episodes"], episodes):
        assert meta["success"] and ep["success"][-1]
        T = len(ep["actions"])
        assert ep["tcp_pose"].shape == (T + 1, 7) and ep["tcp_cmd"].shape == (T, 7)
        assert ep["qpos"].shape == (T + 1, 8) and ep["gripper_cmd"].shape == (T,)
        assert set(ep["object_poses"]) == set(spec.objects)
        flags = ep["subtask_flags"]
        assert flags.shape == (T, len(spec.subtasks))
        ends = meta["subtask_ends"]
        assert all(e >= 0 for e in ends) and ends == sorted(ends) and ends[-1] >= T - 3
        for k in range(len(spec.subtasks)):
            assert flags[ends[k], k]
            if k > 0:  # a subtask never fires before the one before it is done
                assert not flags[: ends[k - 1], k].any()
        # The commanded tcp pose is what the tcp actually followed (A1 actions are meaningful): it
        # trails by about one step (1.25 cm at 0.25 m/s); in clutter a finger may press on a neighbour.
        lag = np.linalg.norm(ep["tcp_pose"][1:, :3] - ep["tcp_cmd"][:, :3], axis=1)
        assert np.percentile(lag, 95) < 0.025 and lag.max() < 0.1


REQUIRED_RATE = {"storage_box_t1": 0.6, "storage_box_t2": 0.6}  # the rest: 0.85


QUICK_RETARGET_TASKS = ("button_pressing",)
"""Re-targeted in the default run; the others take 25 s (mouse) to minutes each on an idle 2-core machine, so
they run in ``make test-slow``."""


@pytest.mark.parametrize(
    "task", [t if t in QUICK_RETARGET_TASKS else pytest.param(t, marks=pytest.mark.slow) for t in TASKS]
)
def test_expert_retargets_to_random_layouts(task):
    episodes, failures = collect_retargeted(task, num=20, seed=0, max_attempts=20, progress=False)
    rate = len(episodes) / 20
    print(f"{task}: re-targeted expert success {len(episodes)}/20 = {rate:.0%}, failures {failures}")
    assert rate >= REQUIRED_RATE.get(task, 0.85)


def _sabotaged(spec, lift: float):
    """The expert with every waypoint raised by ``lift`` metres: it reaches for nothing."""
    expert = {
        v: tuple(
            dataclasses.replace(
                seg,
                carry=None,
                waypoints=tuple(
                    dataclasses.replace(w, xyz=(w.xyz[0], w.xyz[1], w.xyz[2] + lift)) for w in seg.waypoints
                ),
            )
            for seg in segs
        )
        for v, segs in spec.expert.items()
    }
    return dataclasses.replace(spec, expert=expert)


@pytest.mark.parametrize("task", TASKS)
def test_subtask_flags_stay_false_in_a_failed_demo(task):
    spec = load_spec(task)
    env = gym.make(spec.env_id, **demo_env_kwargs())
    demo = spec.source_demos[0]
    env.reset(seed=0, options={"object_poses": {n: list(p) for n, p in demo.object_poses.items()}})
    with pytest.raises(ExecutionFailure) as failure:
        run_expert(env, _sabotaged(spec, 0.06), demo.variant)
    assert failure.value.reason == f"subtask:{spec.subtasks[0].name}"
    *_, info = env.step(np.r_[env.unwrapped.agent.robot.get_qpos()[0, :6].numpy(), 1.0].astype(np.float32))
    assert not any(bool(info[f"subtask_{k}_{s.name}"][0]) for k, s in enumerate(spec.subtasks))
    env.close()


@pytest.mark.slow  # 54 s for button alone, idle; the default run replays generated episodes with the same tool
@pytest.mark.parametrize("task", ["button_pressing", "mouse_placement"])
def test_source_demos_replay_with_maniskills_tool(source, task, tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "atg_maniskill.cli",
            "replay",
            "--traj-path",
            str(source[task] / "trajectory.h5"),
            "--use-first-env-state",
            "-c",
            "pd_ee_pose",
            "--save-traj",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    converted = json.loads(next(source[task].glob("trajectory.state.pd_ee_pose.*.json")).read_text())
    assert len(converted["episodes"]) == len(load_spec(task).source_demos)
    assert all(ep["success"] for ep in converted["episodes"])
    # atg train refuses the converted trajectory (it lacks our per-step extras) in one line, as file or folder
    h5 = next(source[task].glob("trajectory.state.pd_ee_pose.*.h5"))
    folder = tmp_path / "converted"
    folder.mkdir()
    (folder / "trajectory.h5").write_bytes(h5.read_bytes())
    (folder / "trajectory.json").write_text(json.dumps(converted))
    for dataset, message in ((h5, "no dataset in"), (folder, "not a dataset of ours")):
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "atg_maniskill.cli",
                "train",
                str(dataset),
                "--out",
                str(tmp_path / "ckpt"),
                "--preset",
                "smoke",
            ],
            capture_output=True,
            text=True,
        )
        assert out.returncode == 2 and "Traceback" not in out.stderr
        assert message in out.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "ckpt").exists()


def test_unknown_task_is_one_clear_error():
    out = subprocess.run(
        [sys.executable, "-m", "atg_maniskill.cli", "demos", "no_such_task"], capture_output=True, text=True
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert lines[-1].startswith("error: unknown task 'no_such_task'; known tasks:") and "Traceback" not in out.stderr


@pytest.mark.parametrize("task", TASKS)
def test_recorded_joint_positions_and_object_poses_are_the_simulators(task):
    """The driver takes them from the recorded state; they must equal the live reads."""
    spec = load_spec(task)
    env = gym.make(spec.env_id, **demo_env_kwargs())
    env.reset(seed=0)
    u = env.unwrapped
    driver = TcpDriver(env, [])
    target = driver.T_cmd.copy()
    target[2, 3] += 0.05
    driver.move(target, 1.0, 0.2, 0.5)
    rec = driver.rec
    assert np.array_equal(rec.qpos[-1], u.agent.robot.get_qpos()[0].numpy())
    assert not np.array_equal(rec.qpos[0], rec.qpos[-1])
    for name, obj in u.objects.items():
        assert np.array_equal(rec.object_poses[name][-1], obj.pose.raw_pose[0].numpy()), name
    env.close()


def test_teleop_style_source_demos_vary_like_an_operators_and_still_decompose(source, tmp_path):
    from atg_maniskill.decompose.pipeline import decompose
    from atg_maniskill.demos.collect import collect_source

    spec = load_spec("button_pressing")
    scripted = read_dataset(source["button_pressing"])[1]
    teleop = collect_source("button_pressing", tmp_path / "a", style="teleop", seed=0)
    again = collect_source("button_pressing", tmp_path / "b", style="teleop", seed=0)
    assert [len(e.recording.actions) for e in teleop] == [len(e.recording.actions) for e in again]  # seeded
    assert [len(e.recording.actions) for e in teleop] != [len(a["actions"]) for a in scripted]
    for ep, ref in zip(teleop, scripted):
        cmd, ref_cmd = np.array(ep.recording.tcp_cmd), ref["tcp_cmd"]

        # the tremor: third differences of the commanded positions, about 2 mm for a 1 mm tremor,
        # where a min-jerk script's stay below 0.1 mm
        def jerk(c):
            return np.median(np.linalg.norm(np.diff(c[:, :3], n=3, axis=0), axis=1))

        assert 1e-3 < jerk(cmd) < 4e-3 and jerk(ref_cmd) < 1e-4
        assert ep.recording.success[-1]
    result = decompose(spec, tmp_path / "a", tmp_path / "skills")
    assert result["skills"] == len(spec.source_demos)

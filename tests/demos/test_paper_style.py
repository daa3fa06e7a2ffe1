"""Source demos with the paper's diversity (``atg demos --style paper``, issue 35): mouse placement's
and the storage box's two tilted grasps replay to success, lie 180 deg apart, and differ in
manipulability by what docs/results/demo_kinematics.json records; the default tasks' demos are
untouched. Cup hanging's paper-style demos are its default ones (one per hook), replayed with them."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from atg_maniskill.demos.collect import collect_retargeted, collect_source
from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.demos.kinematic_margins import demo_margins
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.geometry import pose_to_matrix

RECORDED = Path(__file__).resolve().parents[2] / "docs" / "results" / "demo_kinematics.json"
TASK = "mouse_placement"
LABELS = {"mouse_placement": "mouse placement, paper style", "storage_box_t0": "storage box T0, paper style"}
"""Each task with two tilted paper-style grasps, and its entry in the recorded report."""


@pytest.fixture(scope="module", params=["mouse_placement", pytest.param("storage_box_t0", marks=pytest.mark.slow)])
def paper_demos(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"paper_{request.param}")
    collect_source(request.param, out, style="paper")
    return request.param, out


def _grasp_in_object_frame(ep, task: str) -> np.ndarray:
    """The tcp's rotation in the frame of the first grasped object at the first closed-gripper command."""
    obj = load_spec(task).subtasks[0].object
    t = int(np.flatnonzero(np.asarray(ep["gripper_cmd"]) < 0)[0])
    T = np.linalg.inv(pose_to_matrix(ep["object_poses"][obj][t])) @ pose_to_matrix(ep["tcp_pose"][t])
    return T[:3, :3]


def test_the_two_grasps_lie_180_degrees_apart_about_the_vertical(paper_demos):
    task, folder = paper_demos
    _, (a, b) = read_dataset(folder)
    a, b = _grasp_in_object_frame(a, task), _grasp_in_object_frame(b, task)
    relative = Rotation.from_matrix(b @ a.T)
    assert np.degrees(relative.magnitude()) == pytest.approx(180, abs=3)
    assert abs(relative.as_rotvec()[2]) / relative.magnitude() > 0.99  # about the object's z axis
    # tilted: the tool's approach axis is 35 deg off the vertical
    tilt = np.degrees(np.arccos(-a[2, 2]))
    assert tilt == pytest.approx(35, abs=3)


def test_their_manipulability_differs_by_the_recorded_amount(paper_demos):
    task, folder = paper_demos
    measured = demo_margins(folder)
    recorded = json.loads(RECORDED.read_text())[LABELS[task]]
    for m, r in zip(measured, recorded):
        assert m["variant"] == r["variant"]
        assert m["min_manipulability"] == pytest.approx(r["min_manipulability"], abs=1e-3)
        assert m["joint_limit_margin_rad"] == pytest.approx(r["joint_limit_margin_rad"], abs=1e-3)
    a, b = measured
    assert a["min_manipulability"] - b["min_manipulability"] > 0.05  # one grasp passes near a singularity


REPLAY_MODE = {"mouse_placement": "pd_ee_pose", "storage_box_t0": "pd_joint_pos"}
"""The control mode each task's demos replay in. Mouse's are converted to ManiSkill's end-effector
control too. T0's replay in the joint control they were recorded in: converted to pd_ee_pose,
``tilted_0`` fails (its default demos convert; not diagnosed yet, issue 35's note)."""


def test_paper_style_demos_replay_with_maniskills_tool(paper_demos, tmp_path):
    task, folder = paper_demos
    mode = REPLAY_MODE[task]
    out = subprocess.run(
        [sys.executable, "-m", "atg_maniskill.cli", "replay", "--traj-path", str(folder / "trajectory.h5")]
        + ["--use-first-env-state", "-c", mode, "--save-traj"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    converted = json.loads(next(folder.glob(f"trajectory.state.{mode}.*.json")).read_text())
    assert [ep["success"] for ep in converted["episodes"]] == [True, True]


@pytest.mark.slow
def test_cup_hangings_paper_style_demos_replay_in_their_recorded_control(tmp_path):
    """Converted to pd_ee_pose, hook_mid's fails (issue 35's note); in pd_joint_pos all three replay."""
    collect_source("cup_hanging", tmp_path, style="paper")
    out = subprocess.run(
        [sys.executable, "-m", "atg_maniskill.cli", "replay", "--traj-path", str(tmp_path / "trajectory.h5")]
        + ["--use-first-env-state", "-c", "pd_joint_pos", "--save-traj"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    converted = json.loads(next(tmp_path.glob("trajectory.state.pd_joint_pos.*.json")).read_text())
    assert [ep["success"] for ep in converted["episodes"]] == [True, True, True]


@pytest.mark.parametrize(
    "task, variants",
    [
        ("cup_hanging", ["hook_low", "hook_mid", "hook_high"]),  # one per hook
        ("beverage_placement", ["slot_front", "slot_back"]),  # demonstrated twice
        ("tea_pouring", ["pour_front", "pour_side", "pour_quick"]),  # three distinct pours
    ],
)
def test_where_the_default_demos_already_follow_the_paper_its_style_is_them(task, variants):
    spec = load_spec(task)
    assert spec.paper_source_demos == spec.source_demos
    assert [d.variant for d in spec.source_demos] == variants


def test_re_targeted_experts_keep_to_the_default_demos_variants():
    assert {"tilted_a", "tilted_b"} <= set(load_spec(TASK).expert)
    episodes, _ = collect_retargeted(TASK, 3, seed=0, progress=False)
    assert [e.variant for e in episodes] == ["grasp_a", "grasp_b", "grasp_a"]


def test_a_task_without_paper_style_demos_is_one_clear_error(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "atg_maniskill.cli", "demos", "button_pressing", "--style", "paper"]
        + ["--out", str(tmp_path / "d")],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "error: --style paper: button_pressing has no paper-style source demos "
        f"(no paper_source_demos in {load_spec('button_pressing').path})"
    ]

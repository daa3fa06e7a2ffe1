"""Source demos with the paper's diversity (``atg demos --style paper``, issue 35): mouse placement's
two tilted grasps replay to success, lie 180 deg apart, and differ in manipulability by what
docs/results/demo_kinematics.json records; the default tasks' demos are untouched."""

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


@pytest.fixture(scope="module")
def paper_demos(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_mouse")
    collect_source(TASK, out, style="paper")
    return out


def _grasp_in_object_frame(ep) -> np.ndarray:
    """The tcp's rotation in the mouse's frame at the first closed-gripper command."""
    t = int(np.flatnonzero(np.asarray(ep["gripper_cmd"]) < 0)[0])
    T = np.linalg.inv(pose_to_matrix(ep["object_poses"]["mouse"][t])) @ pose_to_matrix(ep["tcp_pose"][t])
    return T[:3, :3]


def test_the_two_grasps_lie_180_degrees_apart_about_the_vertical(paper_demos):
    _, (a, b) = read_dataset(paper_demos)
    relative = Rotation.from_matrix(_grasp_in_object_frame(b) @ _grasp_in_object_frame(a).T)
    assert np.degrees(relative.magnitude()) == pytest.approx(180, abs=3)
    assert abs(relative.as_rotvec()[2]) / relative.magnitude() > 0.99  # about the mouse's z axis
    # tilted: the tool's approach axis is 35 deg off the vertical
    tilt = np.degrees(np.arccos(-_grasp_in_object_frame(a)[2, 2]))
    assert tilt == pytest.approx(35, abs=3)


def test_their_manipulability_differs_by_the_recorded_amount(paper_demos):
    measured = demo_margins(paper_demos)
    recorded = json.loads(RECORDED.read_text())["mouse placement, paper style"]
    for m, r in zip(measured, recorded):
        assert m["variant"] == r["variant"]
        assert m["min_manipulability"] == pytest.approx(r["min_manipulability"], abs=1e-3)
        assert m["joint_limit_margin_rad"] == pytest.approx(r["joint_limit_margin_rad"], abs=1e-3)
    a, b = measured
    assert a["min_manipulability"] - b["min_manipulability"] > 0.1  # one grasp passes near a singularity


def test_paper_style_demos_replay_with_maniskills_tool(paper_demos, tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "atg_maniskill.cli", "replay", "--traj-path", str(paper_demos / "trajectory.h5")]
        + ["--use-first-env-state", "-c", "pd_ee_pose", "--save-traj"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    converted = json.loads(next(paper_demos.glob("trajectory.state.pd_ee_pose.*.json")).read_text())
    assert [ep["success"] for ep in converted["episodes"]] == [True, True]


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

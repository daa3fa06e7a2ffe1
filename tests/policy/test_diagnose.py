"""`atg open-loop`: the error metrics against hand-computed cases, and a real report on a checkpoint."""

import json
import subprocess
import sys

import numpy as np
from scipy.spatial.transform import Rotation

from atg_maniskill.geometry import pose_features
from atg_maniskill.policy.config import OpenLoopConfig
from atg_maniskill.policy.diagnose import chunk_errors, open_loop_error


def _action(position, rotvec_deg, gripper):
    q = Rotation.from_rotvec(np.deg2rad(rotvec_deg)).as_quat(scalar_first=True)
    return np.r_[pose_features(np.r_[position, q]), gripper]


def test_chunk_errors_are_the_hand_computed_ones():
    recorded = np.stack([_action([0.1, 0.2, 0.3], [0, 0, 30], 1.0), _action([0.0, 0.0, 0.5], [90, 0, 0], -1.0)])
    predicted = np.stack([_action([0.13, 0.24, 0.3], [0, 0, 40], 0.5), _action([0.0, 0.0, 0.5], [90, 0, 0], -1.0)])
    errors = chunk_errors(predicted[None], recorded[None])
    np.testing.assert_allclose(errors["position_m"], [[0.05, 0.0]], atol=1e-12)
    np.testing.assert_allclose(errors["rotation_deg"], [[10.0, 0.0]], atol=1e-5)
    np.testing.assert_allclose(errors["gripper"], [[0.5, 0.0]])


def test_a_report_on_the_training_demos(smoke_checkpoint, source, tmp_path):
    folder, summary = smoke_checkpoint
    report = open_loop_error(OpenLoopConfig(folder, source["button_pressing"], draws=2, out=tmp_path / "r.json"))
    assert report == json.loads((tmp_path / "r.json").read_text())
    assert report["stride"] == report["action_horizon"] and report["windows"] > report["episodes"] >= 1
    for part in ("first_action", "chunk", "mean_of_draws_chunk"):
        stats = report[part]["position_m"]
        assert 0 <= stats["median"] <= stats["p90"] and np.isfinite(stats["mean"])
    assert report["draw_spread_m"]["mean"] > 0  # two noise draws never coincide
    # the mean of the draws is never further off on average than the draws are (the triangle inequality)
    assert report["mean_of_draws_chunk"]["position_m"]["mean"] <= report["chunk"]["position_m"]["mean"] + 1e-9


def test_a_dataset_of_another_task_is_one_line(smoke_checkpoint, source):
    folder, _ = smoke_checkpoint
    out = subprocess.run(
        [sys.executable, "-m", "atg_maniskill.cli", "open-loop", str(folder), str(source["mouse_placement"])],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "Traceback" not in out.stderr

"""The subtask in progress (policy/phase.py): the phase cue and object-frame actions, against
hand-computed cases, the decomposition's own boundaries, and a rollout."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from atg_maniskill.demos.expert import subtask_ends
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.geometry import pose_features
from atg_maniskill.policy.checkpoint import CheckpointError, load_checkpoint
from atg_maniskill.policy.config import EvaluateConfig, TrainConfig
from atg_maniskill.policy.data import Demos, PhaseUse, load_demos, windows
from atg_maniskill.policy.phase import (
    PhaseSource,
    advance,
    observed_phases,
    one_hot,
    reference_object,
    to_object_frame,
    to_world_frame,
)

TASK = "mouse_placement"


def test_the_phase_counts_the_subtasks_done_in_order():
    flags = np.array([[0, 0], [0, 1], [1, 0], [0, 0], [0, 1], [1, 1]], dtype=bool)
    # subtask 1 firing before subtask 0 has (row 1) does not count; once 0 has (row 2), 1 counts at row 4
    assert advance(0, flags).tolist() == [0, 0, 1, 1, 2, 2]
    assert advance(1, flags[:2]).tolist() == [1, 2]  # going on from phase 1
    assert advance(0, np.array([[1, 1]], dtype=bool)).tolist() == [2]  # both on one state, as subtask_ends allows
    # observation t shows the state after action t - 1
    assert observed_phases(flags).tolist() == [0, 0, 0, 1, 1, 2]
    assert one_hot(1, 2).tolist() == [0.0, 1.0, 0.0]


def test_the_phase_is_the_count_of_subtask_ends_reached():
    """Over random flags, the phase after step t is the number of subtask_ends (the boundary rule of
    generation and decomposition) at or before t."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        flags = rng.uniform(size=(30, 3)) < 0.15
        ends = [e for e in subtask_ends(flags) if e >= 0]
        assert advance(0, flags).tolist() == [sum(e <= t for e in ends) for t in range(30)]


def test_object_frame_actions_are_the_hand_computed_poses():
    T_W_O = np.eye(4)
    T_W_O[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    T_W_O[:3, 3] = [1.0, 2.0, 0.0]
    world = np.r_[pose_features(np.array([1.0, 3.0, 0.5, 1, 0, 0, 0])), -1.0]  # identity rotation, gripper closed
    local = to_object_frame(world, T_W_O)
    # position R^T (p - t) = R_z(-90) (0, 1, 0.5); rotation R_z(-90): columns (0, -1, 0) and (1, 0, 0)
    np.testing.assert_allclose(local, [1.0, 0.0, 0.5, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(to_world_frame(local, T_W_O), world, atol=1e-12)
    chunk = np.stack([world, np.r_[pose_features(np.array([0.2, -0.4, 0.9, 0.5, 0.5, 0.5, 0.5])), 1.0]])
    np.testing.assert_allclose(to_world_frame(to_object_frame(chunk, T_W_O), T_W_O), chunk, atol=1e-12)


def test_each_action_window_is_in_the_frame_of_its_last_observation():
    rng = np.random.default_rng(1)
    T = 5
    act = np.c_[rng.normal(size=(T, 3)), np.tile([1.0, 0, 0, 0, 1, 0], (T, 1)), rng.choice([-1.0, 1.0], T)].astype(
        np.float32
    )
    frames = np.tile(np.eye(4), (T, 1, 1))
    frames[:, :3, 3] = rng.normal(size=(T, 3))
    demos = Demos([np.zeros((T, 3), np.float32)], [act], [], "ATG-MousePlacement-v1", "x", [frames])
    _, act_w = windows(demos, obs_horizon=2, pred_horizon=4)
    for t in range(T):
        ai = np.clip(np.arange(t - 1, t + 3), 0, T - 1)
        np.testing.assert_allclose(act_w[t], to_object_frame(act[ai], frames[t]), atol=1e-6)


def test_the_phase_of_the_source_demos_follows_their_decomposition(source, skills):
    """The phase cue on the source demos changes exactly where decomposition put each subtask's end."""
    spec = load_spec(TASK)
    use = PhaseUse(spec, PhaseSource.from_library(skills[TASK], spec), cue=True, object_frame=True)
    demos = load_demos(source[TASK], list(spec.objects), phase=use)
    plain = load_demos(source[TASK], list(spec.objects))
    segmentation = json.loads((skills[TASK] / "segmentation.json").read_text())["demos"]
    K = len(spec.subtasks)
    for e, (obs, base) in enumerate(zip(demos.obs, plain.obs)):
        np.testing.assert_array_equal(obs[:, : base.shape[1]], base)
        phase = obs[:, base.shape[1] :].argmax(axis=1)
        ends = segmentation[e]["subtask_ends"]
        assert phase.tolist() == [sum(end < t for end in ends) for t in range(len(obs))]
        assert (
            obs[:, base.shape[1] :].sum(axis=1).tolist() == [1.0] * len(obs) and obs.shape[1] == base.shape[1] + K + 1
        )
        grasped = ends[0] + 1
        mouse, pad = reference_object(spec, 0), reference_object(spec, 1)
        assert mouse != pad
        source_poses = plain.obs[e]  # object poses in the observation, spec order
        i = 18 + 9 * list(spec.objects).index(pad)
        np.testing.assert_allclose(demos.frames[e][grasped][:3, 3], source_poses[grasped][i : i + 3], atol=1e-6)


def test_a_phase_policy_trains_acts_and_reports_the_phase_it_reached(source, skills, tmp_path):
    from atg_maniskill.policy.rollout import evaluate
    from atg_maniskill.policy.train import train

    out = tmp_path / "ckpt"
    summary = train(
        TrainConfig(
            source[TASK],
            out,
            preset="smoke",
            iters=10,
            phase_cue=True,
            action_frame="object",
            skills=skills[TASK],
            progress=False,
        )
    )
    assert summary["policy"]["phase_cue"] and summary["policy"]["action_frame"] == "object"
    policy, _ = load_checkpoint(out)
    assert policy.phase_source is not None and policy.obs_dim == summary["obs_dim"]
    report = evaluate(EvaluateConfig(out, episodes=1, progress=False))
    assert 0 <= report["per_episode"][0]["phase_reached"] <= len(load_spec(TASK).subtasks)


def test_checkpoints_from_before_the_phase_load_as_world_frame_policies(smoke_checkpoint, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(smoke_checkpoint[0], old)
    config = json.loads((old / "config.json").read_text())
    for key in ("phase_cue", "action_frame"):
        del config["policy"][key]
    (old / "config.json").write_text(json.dumps(config))
    policy, _ = load_checkpoint(old)
    assert not policy.cfg.phase_cue and policy.cfg.action_frame == "world" and policy.phase_source is None


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(action_frame="tool"), "policy.action_frame is 'tool'"),
        (dict(phase_cue=True), "phase_source is None"),
        (
            dict(
                phase_cue=True,
                phase_source=dict(code="import os\ndef subtask_0_grasp(s):\n    return True\n", library="x"),
            ),
            "refused by the sandbox",
        ),
    ],
)
def test_a_checkpoint_with_a_bad_phase_setting_is_one_clear_error(smoke_checkpoint, tmp_path, change, message):
    bad = tmp_path / "bad"
    shutil.copytree(smoke_checkpoint[0], bad)
    config = json.loads((bad / "config.json").read_text())
    config.update({k: v for k, v in change.items() if k == "phase_source"})
    config["policy"].update({k: v for k, v in change.items() if k != "phase_source"})
    (bad / "config.json").write_text(json.dumps(config))
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(bad)


def test_the_phase_cue_without_a_skill_library_is_one_clear_error(source, tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "atg_maniskill.cli", "train", str(source[TASK]), "--out", str(tmp_path / "c")]
        + ["--preset", "smoke", "--phase-cue"],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        "error: --phase-cue and --action-frame object take the subtask in progress from the task's "
        "discriminators: give --skills SKILLS_DIR, the library the dataset was generated from"
    ]
